"""What `cerebra up` knows about each child, its state file, and the robot stop it sends first on shutdown."""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from cerebra.cli.arm_embodiment import PANDA
from cerebra.cli.procs import ServiceProcess


def say(msg: str) -> None:
    print(f"{'up':>10} | {msg}", flush=True)


@dataclass
class Child:
    """What `up` knows about one service beyond its process."""

    svc: ServiceProcess
    ports: dict[str, int]
    urls: dict[str, str]
    ready_timeout_s: float
    live: Callable[[], bool] = lambda: True  # answers at all (not hung)
    restarts: int = 0
    failures_in_row: int = 0
    started_at: float = 0.0  # monotonic
    restart_at: float | None = None
    next_probe: float = 0.0  # monotonic
    unresponsive_since: float | None = None
    # Port 0: the ports are learnt from the child's announce line (ServiceProcess.ports) once it listens.
    port_keys: dict[str, str] = field(default_factory=dict)   # announce group -> key in `bound`
    bound: dict[str, int] = field(default_factory=dict)       # every child's ports (shared), 0 = not known yet
    argv_for: Callable[[], list[str]] | None = None           # argv from the ports known now (start, restarts)
    urls_for: Callable[[], dict[str, str]] | None = None

    def prepare(self) -> None:
        """Before a start: the argv from the ports known now (a restart binds the ports it had)."""
        if self.argv_for is not None:
            self.svc.argv = self.argv_for()

    def learn_ports(self) -> None:
        """After a start: the ports it bound, for its own restarts, its dependents' argv, the state file."""
        for group, key in self.port_keys.items():
            if group in self.svc.ports:
                self.bound[key] = self.svc.ports[group]
        if self.port_keys:
            self.ports = {kind: self.bound[key] for kind, key in self.port_keys.items()}
        if self.urls_for is not None:
            self.urls = self.urls_for()


def write_state(path: str | None, children: list[Child], args: argparse.Namespace) -> None:
    """Atomically (re)write the state file so a reader never sees half of it."""
    if not path:
        return
    robot = getattr(args, "robot", None)
    state = {
        "pid": os.getpid(),
        "updated_at": time.time(),
        "sim_clock": args.sim_clock,
        "backend": args.backend,
        "robot": robot.kind if robot is not None else None,   # the scenario's robot (cli/embodiments.py)
        "arm": robot is PANDA,   # kept for readers of the older file
        "gateway_url": next((c.urls["api"] for c in children if c.svc.name == "gateway"), None),
        "services": {c.svc.name: {
            "pid": c.svc.proc.pid if c.svc.proc else None,
            "alive": c.svc.alive(),
            "ports": c.ports,
            "urls": c.urls,
            "argv": list(c.svc.argv),
            "restarts": c.restarts,
        } for c in children},
    }
    folder = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(prefix=".cerebra-up-", dir=folder)
    with os.fdopen(fd, "w") as f:
        json.dump(state, f, indent=2)
    os.replace(tmp, path)


def stop_robot(cereb_addr: str, timeout_s: float = 2.0) -> bool:
    """Clear the instruction so the robot stops before anything else goes down."""
    try:
        import grpc

        from cerebra.v1 import cerebellum_pb2, cerebellum_pb2_grpc

        with grpc.insecure_channel(cereb_addr) as ch:
            cerebellum_pb2_grpc.CerebellumStub(ch).Stop(cerebellum_pb2.StopRequest(), timeout=timeout_s)
        return True
    except Exception as err:  # the cerebellum may already be gone; its own SIGTERM still stops the robot
        say(f"could not send Stop to the cerebellum ({type(err).__name__}); its shutdown stops the robot")
        return False
