"""Start a real cerebra-brain whose upstream may be down: wait for it to listen, not to be ready."""

from __future__ import annotations

import os
import subprocess
import tempfile
import time

import httpx
from brain_testutil import BRAIN, Brain

from cerebra.common.polling import wait_until


def start_listening(*args: str, env: dict[str, str] | None = None, timeout_s: float = 60.0) -> Brain:
    errlog = tempfile.TemporaryFile(mode="w+")
    proc = subprocess.Popen([BRAIN, "--host", "127.0.0.1", "--port", "0", *args],
                            env={**os.environ, "PYTHONUNBUFFERED": "1", **(env or {})},
                            stdout=subprocess.PIPE, stderr=errlog, text=True)
    assert proc.stdout is not None
    line = proc.stdout.readline()
    if "listening on" not in line:
        proc.kill()
        errlog.seek(0)
        raise RuntimeError(f"cerebra-brain did not listen: {errlog.read()[-3000:]}")
    client = httpx.Client(base_url=line.strip().rsplit(" ", 1)[1], timeout=60.0)
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:   # loaded: /health shows the backend's own fields
        try:
            if "upstream_up" in client.get("/health").json():
                return Brain(str(client.base_url), proc, client, errlog)
        except (httpx.TransportError, ValueError):
            pass
        time.sleep(0.05)
    proc.kill()
    raise RuntimeError("cerebra-brain did not answer /health")


def brain_log(b: Brain) -> str:
    """What the brain wrote to stderr so far (pread: the shared file offset stays where the brain writes)."""
    fd = b.errlog.fileno()
    return os.pread(fd, os.fstat(fd).st_size, 0).decode(errors="replace")


def health_shows(b: Brain, key: str, value: object, timeout_s: float = 5.0) -> dict:
    """/health once its `key` reads `value` (the brain caches its backend's health for a second)."""
    return wait_until(lambda: (h := b.client.get("/health").json()).get(key) == value and h,
                      timeout_s, f"/health {key} == {value!r}")
