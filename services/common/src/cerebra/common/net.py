"""Small network helpers shared by the CLI's process factories and the tests."""

from __future__ import annotations

import socket


def free_port() -> int:
    """An ephemeral TCP port that is free right now on loopback."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])
