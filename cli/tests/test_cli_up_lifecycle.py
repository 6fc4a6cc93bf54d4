"""`cerebra up` with the real services: a hung (SIGSTOPped) child is replaced, and SIGKILL of `up`
itself leaves no service running (children die with their supervisor: PR_SET_PDEATHSIG)."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from cerebra.common.polling import wait_until
from cerebra.common.procs import console_script

pytestmark = pytest.mark.slow


def _port_free(port: int) -> bool:
    with socket.socket() as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


def _running(pid: int) -> bool:
    """Alive and not a zombie waiting to be reaped."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except (FileNotFoundError, ProcessLookupError, IndexError):
        return False


class Up:
    def __init__(self) -> None:
        folder = Path(tempfile.mkdtemp(prefix="cerebra-up-life-"))
        self.state_file, self.log_file = folder / "state.json", folder / "up.log"
        argv = [console_script("cerebra"), "up", "--backend", "rule", "--state-file", str(self.state_file),
                "--hang-restart-s", "5", "--restart-backoff", "0.2", "--scenario", "stage1"]
        for flag in ("--sim-port", "--sim-metrics-port", "--brain-port", "--cerebellum-port",
                     "--cerebellum-metrics-port", "--gateway-port"):
            argv += [flag, "0"]   # each service binds a free port; `up` reads it back into the state file
        env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"), "PYTHONUNBUFFERED": "1"}
        with open(self.log_file, "w") as out:
            self.proc = subprocess.Popen(argv, stdout=out, stderr=subprocess.STDOUT, env=env,
                                         start_new_session=True)

    def state(self) -> dict[str, Any]:
        return json.loads(self.state_file.read_text())

    def log(self) -> str:
        return self.log_file.read_text(errors="replace")


@pytest.fixture(scope="module")
def stack() -> Iterator[Up]:
    u = Up()
    try:
        wait_until(lambda: u.state_file.exists() or u.proc.poll() is not None, 200, "cerebra up to be healthy")
        assert u.proc.poll() is None, u.log()
        yield u
    finally:
        if u.proc.poll() is None:
            u.proc.send_signal(signal.SIGTERM)
            try:
                u.proc.wait(60)
            except subprocess.TimeoutExpired:
                os.killpg(u.proc.pid, signal.SIGKILL)


def test_a_sigstopped_cerebellum_is_replaced(stack: Up) -> None:
    before = stack.state()["services"]["cerebellum"]
    old = before["pid"]
    os.kill(old, signal.SIGSTOP)
    try:
        def replaced() -> bool:
            st = stack.state()["services"]["cerebellum"]
            return bool(st["restarts"] > before["restarts"] and st["alive"] and st["pid"] != old)

        wait_until(replaced, 120, "up to replace the stopped cerebellum", swallow=True)
    finally:
        if _running(old):
            os.kill(old, signal.SIGCONT)
    assert "cerebellum (pid" in stack.log() and "has not answered its health probe for 5 s" in stack.log()
    assert not _running(old)


def test_sigkill_of_up_leaves_no_service_running(stack: Up) -> None:
    services = stack.state()["services"]
    pids = [s["pid"] for s in services.values()]
    ports = [p for s in services.values() for p in s["ports"].values()]
    assert all(_running(p) for p in pids) and not any(_port_free(p) for p in ports)
    stack.proc.send_signal(signal.SIGKILL)
    stack.proc.wait(10)
    wait_until(lambda: not any(_running(p) for p in pids), 30, "every child to end with its supervisor")
    wait_until(lambda: all(_port_free(p) for p in ports), 30, "every port to be free")
