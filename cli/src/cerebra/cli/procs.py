"""The stack's service factories: sim, brain and cerebellum on loopback, on the ports they bind (port 0).

Used by `cerebra up`, `cerebra eval`, `cerebra record` and the benchmarks. The generic process
handling lives in `cerebra.common.procs`.
"""

from __future__ import annotations

import os
import time
import urllib.error
import urllib.request
from collections.abc import Callable, Sequence

from cerebra.cli.stackclient import StackError
from cerebra.common.net import free_port
from cerebra.common.polling import wait_until
from cerebra.common.procs import (
    BRAIN_ANNOUNCE,
    CEREBELLUM_ANNOUNCE,
    SIM_ANNOUNCE,
    ProcessGroup,
    ServiceProcess,
    console_script,
    grpc_ok,
    http_ok,
)

__all__ = ["LOOPBACK", "ProcessGroup", "ServiceProcess", "brain_process", "brain_ready", "cerebellum_process",
           "console_script", "free_port", "grpc_ok", "launch", "http_ok", "sim_process", "wait_until"]


def brain_ready(health_url: str) -> bool:
    """The brain's /health answers 200 and does not say `ready: false` (503 while a model loads)."""
    return brain_health(health_url)[0]


def brain_health(health_url: str) -> tuple[bool, dict[str, object] | None]:
    """(ready, /health body or None when it does not answer with JSON)."""
    import json

    try:
        with urllib.request.urlopen(health_url, timeout=1.0) as resp:
            body = json.loads(resp.read() or b"{}")
            return resp.status == 200 and body.get("ready", True) is not False, body
    except urllib.error.HTTPError as err:   # 503: loading, or its upstream cannot serve
        try:
            body = json.loads(err.read() or b"{}")
        except ValueError:
            return False, None
        return False, body if isinstance(body, dict) else None
    except (urllib.error.URLError, OSError, ValueError):
        return False, None


class BrainUnusableError(StackError):
    """The brain answers, but says it cannot serve (its upstream refuses us or stays unreachable)."""


UPSTREAM_GRACE_S = 10.0   # an upstream still unreachable this long after the brain answers: give up


class BrainReadiness:
    """`ServiceProcess.ready` for a brain: True once ready; BrainUnusableError (a message, no traceback) as
    soon as /health names an upstream error, or once its upstream stayed unreachable for `grace_s`;
    `accept_unready`: True as soon as the brain answers at all (eval --brain-may-fail: failures counted)."""

    def __init__(self, health_url: str, grace_s: float = UPSTREAM_GRACE_S, accept_unready: bool = False,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.url, self.grace_s, self.accept_unready, self.clock = health_url, grace_s, accept_unready, clock
        self._down_since: float | None = None

    def __call__(self) -> bool:
        ready, body = brain_health(self.url)
        if ready or body is None:
            return ready
        if self.accept_unready:
            return True
        return self.judge(body)

    def judge(self, body: dict[str, object]) -> bool:
        """False (not yet) or BrainUnusableError, from a not-ready /health body."""
        if body.get("upstream_error"):
            raise BrainUnusableError(f"the brain cannot serve: {body['upstream_error']} (its /health: {self.url})")
        if body.get("upstream_up") is False:
            now = self.clock()
            self._down_since = now if self._down_since is None else self._down_since
            if now - self._down_since >= self.grace_s:
                raise BrainUnusableError(
                    f"the brain's upstream {body.get('upstream', '')} is unreachable ({self.grace_s:g} s after the "
                    "brain started answering); start it or fix its URL, or pass --brain-may-fail to run anyway "
                    "and count the failures")
        else:
            self._down_since = None
        return False


# Factories for services on loopback, shared by eval, record and the benchmarks. Each one starts its service on
# port 0 and reads back the ports it bound (no port is picked first and bound later), then returns the process
# (started, not yet ready: ProcessGroup.add or wait_ready waits for that) and the addresses callers need.
LOOPBACK = "127.0.0.1"
LISTEN_TIMEOUT_S = 300.0   # a sim or brain may load for a while before it listens


PORT_FLAGS = {"--grpc-port": "grpc", "--metrics-port": "metrics", "--port": "http"}   # flag -> announced port


def launch(svc: ServiceProcess, timeout_s: float = LISTEN_TIMEOUT_S) -> dict[str, int]:
    """Start `svc` (port 0 in its argv, `announce` set) and wait until it says which ports it bound; stopped
    again (and the error raised) if it exits or stays silent. Its argv then names the bound ports, so a
    restart (svc.stop(); svc.start()) comes back where its clients look for it."""
    svc.start()
    try:
        ports = svc.wait_ports(timeout_s)
    except BaseException:
        svc.stop()
        raise
    svc.argv = pinned(svc.argv, ports)
    return ports


def pinned(argv: Sequence[str], ports: dict[str, int]) -> list[str]:
    """`argv` with each `--<kind>-port 0` replaced by the port the service bound."""
    out = list(argv)
    for i in range(len(out) - 1):
        kind = PORT_FLAGS.get(out[i])
        if kind in ports and out[i + 1] == "0":
            out[i + 1] = str(ports[kind])
    return out


def sim_process(name: str = "sim", *, clock: str, scenario: str | None = None, seed: int | None = None,
                env: dict[str, str] | None = None) -> tuple[ServiceProcess, str, str]:
    """cerebra-sim, started -> (process, gRPC address, metrics base URL)."""
    argv = [console_script("cerebra-sim"), "--host", LOOPBACK, "--grpc-port", "0", "--metrics-port", "0",
            "--clock", clock]
    if scenario is not None:
        argv += ["--scenario", scenario]
    if seed is not None:
        argv += ["--seed", str(seed)]
    svc = ServiceProcess(name, argv, env={"MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"), **(env or {})},
                         announce=SIM_ANNOUNCE)
    ports = launch(svc)
    addr = f"{LOOPBACK}:{ports['grpc']}"
    svc.ready = lambda: grpc_ok(addr)
    return svc, addr, f"http://{LOOPBACK}:{ports['metrics']}"


def brain_process(backend: str = "rule", *, name: str = "brain", env: dict[str, str] | None = None,
                  accept_unready: bool = False) -> tuple[ServiceProcess, str]:
    """cerebra-brain, started -> (process, base URL); ready once the backend has loaded (BrainReadiness: fails
    fast with the brain's reason when its upstream cannot serve)."""
    svc = ServiceProcess(name, [console_script("cerebra-brain"), "--host", LOOPBACK, "--port", "0"],
                         env={"VLA_BACKEND": backend, **(env or {})}, announce=BRAIN_ANNOUNCE)
    url = f"http://{LOOPBACK}:{launch(svc)['http']}"
    svc.ready = BrainReadiness(url + "/health", accept_unready=accept_unready)
    return svc, url


def cerebellum_process(name: str = "cerebellum", *, sim_addr: str, brain_url: str, brain_hz: float,
                       lockstep: bool, env: dict[str, str] | None = None) -> tuple[ServiceProcess, str, str]:
    """cerebra-cerebellum, started -> (process, gRPC address, metrics base URL). Its sim must be serving."""
    argv = [console_script("cerebra-cerebellum"), "--host", LOOPBACK, "--grpc-port", "0", "--metrics-port", "0",
            "--sim-addr", sim_addr, "--brain-url", brain_url, "--brain-hz", repr(brain_hz)]
    if lockstep:
        argv.append("--lockstep")
    svc = ServiceProcess(name, argv, env=dict(env or {}), announce=CEREBELLUM_ANNOUNCE)
    ports = launch(svc, 120.0)
    addr = f"{LOOPBACK}:{ports['grpc']}"
    svc.ready = lambda: grpc_ok(addr)
    return svc, addr, f"http://{LOOPBACK}:{ports['metrics']}"
