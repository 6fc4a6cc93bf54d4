"""A real `cerebra-brain` process on an ephemeral loopback port, for any package's tests."""

from __future__ import annotations

import os
import selectors
import subprocess
import tempfile
import time
from dataclasses import dataclass
from typing import IO

import httpx

from cerebra.common.polling import deadline_scale
from cerebra.common.procs import console_script, with_parent_death_signal


@dataclass
class Brain:
    url: str
    proc: subprocess.Popen[str]
    client: httpx.Client
    errlog: IO[str]

    def stderr(self) -> str:
        self.errlog.seek(0)
        return self.errlog.read()


def start_brain(*args: str, env: dict[str, str] | None = None, ready_timeout_s: float = 60.0,
                wait_ready: bool = True) -> Brain:
    """Start cerebra-brain on port 0, read the bound port from its stdout, wait for /health 200
    (`wait_ready` False: only until it listens)."""
    full_env = {**os.environ, "PYTHONUNBUFFERED": "1", **(env or {})}
    errlog = tempfile.TemporaryFile(mode="w+")
    argv = with_parent_death_signal([console_script("cerebra-brain"), "--host", "127.0.0.1", "--port", "0", *args])
    proc = subprocess.Popen(argv, env=full_env, stdout=subprocess.PIPE, stderr=errlog, text=True)
    assert proc.stdout is not None

    def fail(why: str) -> RuntimeError:
        proc.kill()
        proc.wait(5)
        errlog.seek(0)
        return RuntimeError(f"cerebra-brain {why}: {errlog.read()[-3000:]}")

    sel = selectors.DefaultSelector()
    sel.register(proc.stdout, selectors.EVENT_READ)
    deadline = time.monotonic() + ready_timeout_s * deadline_scale()
    while True:
        if time.monotonic() > deadline:
            raise fail("did not start")
        if not sel.select(timeout=0.5):
            continue
        line = proc.stdout.readline()
        if not line:
            raise fail("exited before listening")
        if "listening on" in line:
            break
    url = line.strip().rsplit(" ", 1)[1]
    client = httpx.Client(base_url=url, timeout=60.0)
    if not wait_ready:
        return Brain(url, proc, client, errlog)
    while time.monotonic() < deadline and proc.poll() is None:
        try:
            if client.get("/health").status_code == 200:
                return Brain(url, proc, client, errlog)
        except httpx.TransportError:
            pass
        time.sleep(0.05)
    client.close()
    raise fail("not ready")


def stop_brain(b: Brain) -> None:
    b.client.close()
    b.errlog.close()
    b.proc.terminate()
    try:
        b.proc.wait(10)
    except subprocess.TimeoutExpired:
        b.proc.kill()
        b.proc.wait(5)
