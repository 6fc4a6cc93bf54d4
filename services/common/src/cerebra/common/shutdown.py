"""A requested stop is not a failure: SIGTERM ends an HTTP service with status 0."""

from __future__ import annotations

import signal
from types import FrameType


def exit_zero_on_sigterm() -> None:
    """Call before starting uvicorn. uvicorn re-raises the signal that stopped it once its graceful
    shutdown is done; with SIGTERM's default action that kills the process (status 143) after a
    clean stop. With this handler the re-raised signal, or one that comes before uvicorn listens,
    ends the process with status 0."""
    signal.signal(signal.SIGTERM, _exit_zero)


def _exit_zero(signum: int, frame: FrameType | None) -> None:
    raise SystemExit(0)
