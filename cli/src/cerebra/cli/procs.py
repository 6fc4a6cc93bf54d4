"""The stack's service factories: sim, brain and cerebellum on free loopback ports.

Used by `cerebra up`, `cerebra eval`, `cerebra record` and the benchmarks. The generic process
handling lives in `cerebra.common.procs`.
"""

from __future__ import annotations

import os
import urllib.error
import urllib.request

from cerebra.common.net import free_port
from cerebra.common.polling import wait_until
from cerebra.common.procs import ProcessGroup, ServiceProcess, console_script, grpc_ok, http_ok

__all__ = ["LOOPBACK", "ProcessGroup", "ServiceProcess", "brain_process", "brain_ready", "cerebellum_process",
           "console_script", "free_port", "grpc_ok", "http_ok", "sim_process", "wait_until"]


def brain_ready(health_url: str) -> bool:
    """The brain's /health answers 200 and does not say `ready: false` (503 while a model loads)."""
    import json

    try:
        with urllib.request.urlopen(health_url, timeout=1.0) as resp:
            body = json.loads(resp.read() or b"{}")
            return resp.status == 200 and body.get("ready", True) is not False
    except (urllib.error.URLError, OSError, ValueError):
        return False


# Factories for services on free loopback ports, shared by eval, record and the benchmarks.
# Each returns the process (not started) and the addresses callers need.
LOOPBACK = "127.0.0.1"


def sim_process(name: str = "sim", *, clock: str, scenario: str | None = None, seed: int | None = None,
                env: dict[str, str] | None = None) -> tuple[ServiceProcess, str, str]:
    """cerebra-sim -> (process, gRPC address, metrics base URL)."""
    port, mport = free_port(), free_port()
    addr = f"{LOOPBACK}:{port}"
    argv = [console_script("cerebra-sim"), "--host", LOOPBACK, "--grpc-port", str(port),
            "--metrics-port", str(mport), "--clock", clock]
    if scenario is not None:
        argv += ["--scenario", scenario]
    if seed is not None:
        argv += ["--seed", str(seed)]
    svc = ServiceProcess(name, argv, env={"MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"), **(env or {})},
                         ready=lambda: grpc_ok(addr))
    return svc, addr, f"http://{LOOPBACK}:{mport}"


def brain_process(backend: str = "rule", *, name: str = "brain",
                  env: dict[str, str] | None = None) -> tuple[ServiceProcess, str]:
    """cerebra-brain -> (process, base URL); ready once the backend has loaded."""
    port = free_port()
    url = f"http://{LOOPBACK}:{port}"
    svc = ServiceProcess(name, [console_script("cerebra-brain"), "--host", LOOPBACK, "--port", str(port)],
                         env={"VLA_BACKEND": backend, **(env or {})}, ready=lambda: brain_ready(url + "/health"))
    return svc, url


def cerebellum_process(name: str = "cerebellum", *, sim_addr: str, brain_url: str, brain_hz: float,
                       lockstep: bool, env: dict[str, str] | None = None) -> tuple[ServiceProcess, str, str]:
    """cerebra-cerebellum -> (process, gRPC address, metrics base URL)."""
    port, mport = free_port(), free_port()
    addr = f"{LOOPBACK}:{port}"
    argv = [console_script("cerebra-cerebellum"), "--host", LOOPBACK, "--grpc-port", str(port),
            "--metrics-port", str(mport), "--sim-addr", sim_addr, "--brain-url", brain_url,
            "--brain-hz", repr(brain_hz)]
    if lockstep:
        argv.append("--lockstep")
    return ServiceProcess(name, argv, env=dict(env or {}), ready=lambda: grpc_ok(addr)), addr, f"http://{LOOPBACK}:{mport}"
