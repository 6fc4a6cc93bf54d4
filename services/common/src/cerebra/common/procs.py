"""Run service processes: start, wait until ready, stop in reverse order (graceful, then SIGKILL).

Shared by the CLI (`cerebra up`, eval, record, the benchmarks) and the multi-process tests,
so every one of them runs the real console scripts the containers run.

Ports: start a service on port 0 and give it an `announce` pattern; the ports it bound are read back from
the line it logs once listening (named groups -> `ports`), so no port is picked first and bound later by
someone else. Every process keeps the last TAIL_LINES lines of its output (`tail`), for error messages
and for the logs a failing test attaches (cerebra.testsupport.launcher).

On Linux every child gets SIGTERM when the thread that started it dies (PR_SET_PDEATHSIG, set by a
small shim it runs first: with_parent_death_signal), so a supervisor killed with SIGKILL leaves no
services orphaned on their ports. The death signal follows the *thread* that started the child:
start children from the main thread or a long-lived one.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import threading
import time
import urllib.error
import urllib.request
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import IO, ClassVar

from cerebra.common.polling import deadline_scale

TAIL_LINES = 200
# The line each service logs once its ports are bound (port 0 -> the port it got).
SIM_ANNOUNCE = re.compile(r"gRPC listening on [^ ]+:(?P<grpc>\d+) .*metrics on [^ ]+:(?P<metrics>\d+)")
BRAIN_ANNOUNCE = re.compile(r"cerebra-brain listening on http://[^ ]+:(?P<http>\d+)")
CEREBELLUM_ANNOUNCE = re.compile(r"cerebellum up: gRPC [^ ]+:(?P<grpc>\d+), metrics (?P<metrics>\d+)")
GATEWAY_ANNOUNCE = re.compile(r"Uvicorn running on https?://[^ ]+:(?P<http>\d+)")

PR_SET_PDEATHSIG = 1  # <linux/prctl.h>

# Run in the child before the service: set the parent-death signal (it survives exec), end at once if the parent
# is already gone, then exec the service in the same process. A small exec'd program rather than a preexec
# function: a preexec_fn forces a plain fork() of a process full of threads (gRPC's among them), whose
# fork handlers can abort the child before it execs; without one, subprocess uses vfork/posix_spawn.
_PDEATHSIG_SHIM = ("import ctypes, os, signal, sys\n"
                   "ctypes.CDLL(None).prctl(1, int(signal.SIGTERM), 0, 0, 0)\n"
                   "os.getppid() == int(sys.argv[1]) or os._exit(1)\n"
                   "os.execvp(sys.argv[2], sys.argv[2:])\n")


def with_parent_death_signal(argv: Sequence[str], parent_pid: int | None = None) -> list[str]:
    """`argv` run so that it gets SIGTERM when the thread that starts it dies (Linux; elsewhere `argv` as is).
    If that parent is already gone when the child sets the signal (it started it, then got SIGKILL), the child
    ends itself. The death signal follows the *thread*: start children from the main thread or a long-lived one."""
    if not sys.platform.startswith("linux"):
        return list(argv)
    return [sys.executable, "-S", "-c", _PDEATHSIG_SHIM, str(parent_pid or os.getpid()), *argv]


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

    announce: re.Pattern[str] | None = None  # the "listening" line; its named groups are the bound ports
    ports: dict[str, int] = field(default_factory=dict)
    on_line: Callable[[str], None] | None = None   # called with every line of output (from the reader thread)
    tail: deque[str] = field(default_factory=lambda: deque(maxlen=TAIL_LINES))
    started: ClassVar[list[ServiceProcess]] = []   # every process started here, for test reports
    _announced: threading.Event = field(default_factory=threading.Event, repr=False)

    def start(self) -> ServiceProcess:
        """Start the process (a no-op when it is already running: a factory may have started it to learn its
        ports). The command's output is always read: into `tail`, `ports`, and `log` when set."""
        if self.alive():
            return self
        env = {**os.environ, "PYTHONUNBUFFERED": "1", **self.env}
        argv = with_parent_death_signal(self.argv) if self.die_with_parent else list(self.argv)
        self._announced.clear()
        self.tail.append(f"$ {' '.join(self.argv)}\n")
        self.proc = subprocess.Popen(
            argv, env=env, stdout=subprocess.PIPE, stdin=subprocess.DEVNULL,
            stderr=subprocess.STDOUT, text=True, errors="replace", start_new_session=True)
        ServiceProcess.started.append(self)
        threading.Thread(target=self._pump, args=(self.proc,), name=f"log-{self.name}", daemon=True).start()
        return self

    def _pump(self, proc: subprocess.Popen[str]) -> None:
        assert proc.stdout
        prefix = f"{self.colour}{self.name:>10} |{RESET if self.colour else ''} "
        for line in proc.stdout:
            self.tail.append(line)
            if self.on_line is not None:
                self.on_line(line)
            if self.announce is not None and not self._announced.is_set():
                m = self.announce.search(line)
                if m:
                    self.ports.update({k: int(v) for k, v in m.groupdict().items() if v})
                    self._announced.set()
            log = self.log
            if log is None:
                continue
            try:
                log.write(prefix + line)
                log.flush()
            except ValueError:  # log closed during shutdown
                self.log = None

    def output(self, lines: int = 40) -> str:
        """The last `lines` lines of the command's output."""
        return "".join(list(self.tail)[-lines:])

    def wait_ports(self, timeout_s: float = 60.0) -> dict[str, int]:
        """Wait for the announce line; the ports it names. RuntimeError (with its output) if it exits first."""
        if self.announce is None:
            return self.ports
        timeout_s *= deadline_scale()
        deadline = time.monotonic() + timeout_s
        while not self._announced.wait(0.05):
            if not self.alive():
                self._announced.wait(0.5)   # the pump may still be reading its last lines
                if self._announced.is_set():
                    break
                raise RuntimeError(f"{self.name} exited with code {self.returncode()} before listening:\n"
                                   f"{self.output()}")
            if time.monotonic() > deadline:
                raise TimeoutError(f"{self.name} did not say where it listens after {timeout_s:.0f}s:\n"
                                   f"{self.output()}")
        return self.ports

    def returncode(self) -> int | None:
        return self.proc.poll() if self.proc else None

    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def wait_ready(self, timeout_s: float = 60.0) -> None:
        """Wait for the announce line (if any), then for `ready`; deadlines scaled by deadline_scale()."""
        self.wait_ports(timeout_s)
        timeout_s *= deadline_scale()
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if not self.alive():
                raise RuntimeError(f"{self.name} exited with code {self.returncode()} before becoming ready:\n"
                                   f"{self.output()}")
            if self.ready():
                return
            time.sleep(0.1)
        raise TimeoutError(f"{self.name} not ready after {timeout_s:.0f}s:\n{self.output()}")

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

    def attach(self, svc: ServiceProcess) -> None:
        """Give `svc` the group's log (and a colour) unless it has one: before its start, for its first lines."""
        if self.log and not svc.log:
            svc.log = self.log
            svc.colour = COLOURS[len(self.services) % len(COLOURS)] if self.log.isatty() else ""

    def add(self, svc: ServiceProcess, wait_s: float = 60.0) -> ServiceProcess:
        """Start `svc` (unless running already) and wait until it is ready; on failure stop the whole group."""
        return self.wait(self.launch(svc), wait_s)

    def launch(self, svc: ServiceProcess) -> ServiceProcess:
        """Start `svc` without waiting: services that do not need each other start side by side."""
        self.attach(svc)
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
