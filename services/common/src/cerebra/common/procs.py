"""Run service processes: start, wait until ready, stop in reverse order (graceful, then SIGKILL).

Shared by the CLI (`cerebra up`, eval, record, the benchmarks) and the multi-process tests,
so every one of them runs the real console scripts the containers run.

On Linux every child gets SIGTERM when the thread that started it dies (PR_SET_PDEATHSIG), so
a supervisor killed with SIGKILL leaves no services orphaned on their ports. The death signal
follows the *thread* that forked: start children from the main thread or a long-lived one.
"""

from __future__ import annotations

import ctypes
import os
import signal
import subprocess
import sys
import threading
import time
import urllib.error
import urllib.request
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import IO

PR_SET_PDEATHSIG = 1  # <linux/prctl.h>


def _load_prctl() -> Callable[..., int] | None:
    """libc's prctl, looked up once in the parent (a preexec function must not import or allocate much)."""
    if not sys.platform.startswith("linux"):
        return None
    try:
        prctl: Callable[..., int] = ctypes.CDLL(None, use_errno=True).prctl
        return prctl
    except (OSError, AttributeError):
        return None


_PRCTL = _load_prctl()


def die_with_parent(parent_pid: int) -> Callable[[], None] | None:
    """A preexec function: SIGTERM this child when its parent (thread) dies. If the parent is already
    gone by the time the child sets it (it forked, then got SIGKILL), the child ends itself."""
    prctl = _PRCTL
    if prctl is None:
        return None

    def preexec() -> None:
        prctl(PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0)
        if os.getppid() != parent_pid:
            os.kill(os.getpid(), signal.SIGTERM)

    return preexec


COLOURS = ["\033[36m", "\033[35m", "\033[33m", "\033[32m", "\033[34m", "\033[31m"]
RESET = "\033[0m"


def http_ok(url: str, timeout_s: float = 1.0) -> bool:
    try:
        with urllib.request.urlopen(url, timeout=timeout_s) as resp:
            return bool(200 <= resp.status < 300)
    except (urllib.error.URLError, OSError, ValueError):
        return False


def http_answers(url: str, timeout_s: float = 2.0) -> bool:
    """The server answers HTTP at all (any status: a brain still loading its model says 503)."""
    try:
        with urllib.request.urlopen(url, timeout=timeout_s):
            return True
    except urllib.error.HTTPError:
        return True
    except (urllib.error.URLError, OSError, ValueError):
        return False


def grpc_answers(target: str, timeout_s: float = 2.0) -> bool:
    """The gRPC server answers its health service at all (SERVING or not): it is not hung or gone."""
    import grpc
    from grpc_health.v1 import health_pb2, health_pb2_grpc

    with grpc.insecure_channel(target) as channel:
        try:
            health_pb2_grpc.HealthStub(channel).Check(health_pb2.HealthCheckRequest(), timeout=timeout_s)
        except grpc.RpcError as err:
            return err.code() not in (grpc.StatusCode.UNAVAILABLE, grpc.StatusCode.DEADLINE_EXCEEDED)
    return True


def grpc_ok(target: str, timeout_s: float = 1.0) -> bool:
    import grpc

    from cerebra.common.grpc_util import check_health

    with grpc.insecure_channel(target) as channel:
        return check_health(channel, timeout_s=timeout_s)


@dataclass
class ServiceProcess:
    """One service process: argv, extra env, and how to tell it is ready."""

    name: str
    argv: Sequence[str]
    env: dict[str, str] = field(default_factory=dict)
    ready: Callable[[], bool] = lambda: True
    log: IO[str] | None = None  # where prefixed output goes; None = inherit nothing (discard)
    colour: str = ""
    proc: subprocess.Popen[str] | None = None
    die_with_parent: bool = True  # Linux: SIGTERM when the starting thread dies

    def start(self) -> ServiceProcess:
        env = {**os.environ, "PYTHONUNBUFFERED": "1", **self.env}
        preexec = die_with_parent(os.getpid()) if self.die_with_parent else None
        self.proc = subprocess.Popen(
            list(self.argv), env=env, stdout=subprocess.PIPE if self.log else subprocess.DEVNULL,
            stderr=subprocess.STDOUT, text=True, start_new_session=True, preexec_fn=preexec)
        if self.log:
            threading.Thread(target=self._pump, name=f"log-{self.name}", daemon=True).start()
        return self

    def _pump(self) -> None:
        assert self.proc and self.proc.stdout and self.log
        prefix = f"{self.colour}{self.name:>10} |{RESET if self.colour else ''} "
        for line in self.proc.stdout:
            try:
                self.log.write(prefix + line)
                self.log.flush()
            except ValueError:  # log closed during shutdown
                return

    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def wait_ready(self, timeout_s: float = 60.0) -> None:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if not self.alive():
                code = self.proc.returncode if self.proc else None
                raise RuntimeError(f"{self.name} exited with code {code} before becoming ready")
            if self.ready():
                return
            time.sleep(0.1)
        raise TimeoutError(f"{self.name} not ready after {timeout_s:.0f}s")

    def signal(self, sig: int) -> None:
        if self.alive():
            assert self.proc
            try:
                os.killpg(self.proc.pid, sig)
            except ProcessLookupError:
                pass

    def stop(self, timeout_s: float = 10.0) -> int | None:
        """SIGTERM (graceful; SIGCONT too, so a stopped process sees it), then SIGKILL after `timeout_s`."""
        if self.proc is None:
            return None
        self.signal(signal.SIGTERM)
        self.signal(signal.SIGCONT)
        try:
            return self.proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            self.signal(signal.SIGKILL)
            return self.proc.wait(5)


class ProcessGroup:
    """Services started in order and stopped in reverse order (so the robot stops before the sim goes)."""

    def __init__(self, log: IO[str] | None = None) -> None:
        self.log = log
        self.services: list[ServiceProcess] = []

    def add(self, svc: ServiceProcess, wait_s: float = 60.0) -> ServiceProcess:
        """Start `svc` and wait until it is ready (on failure every service started is stopped)."""
        return self.wait(self.launch(svc), wait_s)

    def launch(self, svc: ServiceProcess) -> ServiceProcess:
        """Start `svc` without waiting: services that do not need each other start side by side."""
        if self.log and not svc.log:
            svc.log = self.log
            svc.colour = COLOURS[len(self.services) % len(COLOURS)] if self.log.isatty() else ""
        self.services.append(svc)
        try:
            svc.start()
        except Exception:
            self.stop()
            raise
        return svc

    def wait(self, svc: ServiceProcess, wait_s: float = 60.0) -> ServiceProcess:
        """Wait until a launched `svc` is ready (on failure every service started is stopped)."""
        try:
            svc.wait_ready(wait_s)
        except Exception:
            self.stop()
            raise
        return svc

    def __getitem__(self, name: str) -> ServiceProcess:
        return next(s for s in self.services if s.name == name)

    def stop(self) -> None:
        for svc in reversed(self.services):
            svc.stop()

    def __enter__(self) -> ProcessGroup:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


def console_script(name: str) -> str:
    """Path of an installed console script next to this interpreter (works without an activated venv)."""
    candidate = os.path.join(os.path.dirname(sys.executable), name)
    return candidate if os.path.exists(candidate) else name
