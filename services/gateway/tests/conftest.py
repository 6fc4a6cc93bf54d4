"""Fixtures: a real sim + cerebellum (console scripts, free ports) and gateway processes in front of them."""

from __future__ import annotations

import os
import socket
import sys
import threading
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import IO

import pytest

sys.path.insert(0, str(Path(__file__).parent))  # --import-mode=importlib: make gateway_testutil importable

from gateway_testutil import ALERTS_TOKEN, BRAIN_PATH, Gateway, Robot, StandinBrain, map_debug, start_robot

from cerebra.common.net import free_port
from cerebra.common.procs import GATEWAY_ANNOUNCE, ServiceProcess, console_script, http_ok


@pytest.fixture(scope="session")
def robot() -> Iterator[Robot]:
    r = start_robot()
    yield r
    r.cerebellum.stop()
    r.sim.stop()


@pytest.fixture(scope="session")
def arm_robot() -> Iterator[Robot]:
    """A real arm sim (robosuite Panda, lift) and a cerebellum with no brain."""
    r = start_robot("-arm", scenario="lift")
    yield r
    r.cerebellum.stop()
    r.sim.stop()


@pytest.fixture(scope="session")
def arm_gateway(arm_robot: Robot) -> Iterator[Gateway]:
    """A gateway without auth or rate limit in front of the arm."""
    g = launch_gateway(cerebellum_addr=arm_robot.cerebellum_addr, sim_addr=arm_robot.sim_addr, rate_limit_per_min=0)
    yield g
    g.proc.stop()


@pytest.fixture(scope="session")
def thinking_robot() -> Iterator[tuple[Robot, StandinBrain]]:
    """A real sim and cerebellum whose brain answers with a known debug object (map, path, target, pose)."""
    brain = StandinBrain(map_debug(BRAIN_PATH, target=[1.0, 1.0], pose=[-1.0, -1.0, 0.0]))
    r = start_robot("-thinking", brain_url=brain.url)
    yield r, brain
    r.cerebellum.stop()
    r.sim.stop()
    brain.close()


def launch_gateway(log: IO[str] | None = None, **settings: object) -> Gateway:
    """Start `cerebra-gateway` on port 0 (the port it binds read back) with GATEWAY_* env from keyword arguments."""
    env = {f"GATEWAY_{k.upper()}": str(v) for k, v in settings.items()}
    env.update({"GATEWAY_HOST": "127.0.0.1", "GATEWAY_PORT": "0"})
    log = log or (sys.stderr if os.environ.get("GATEWAY_TEST_LOGS") else None)
    proc = ServiceProcess("gateway", [console_script("cerebra-gateway")], env=env, log=log,
                          announce=GATEWAY_ANNOUNCE)
    proc.ready = lambda: http_ok(f"http://127.0.0.1:{proc.ports['http']}/health")
    proc.start()
    try:
        proc.wait_ready(60)
    except BaseException:
        proc.stop()
        raise
    return Gateway(f"http://127.0.0.1:{proc.ports['http']}", proc)


@pytest.fixture(scope="module")
def start_gateway() -> Iterator[Callable[..., Gateway]]:
    """A factory of gateways (see launch_gateway), all stopped after the module."""
    started: list[Gateway] = []

    def _start(log: IO[str] | None = None, **settings: object) -> Gateway:
        started.append(launch_gateway(log, **settings))
        return started[-1]

    yield _start
    for g in started:
        g.proc.stop()


@pytest.fixture(scope="session")
def open_gateway(robot: Robot) -> Iterator[Gateway]:
    """A gateway without auth or rate limit in front of the session's robot (the alert webhook has its own
    credential, ALERTS_TOKEN)."""
    g = launch_gateway(cerebellum_addr=robot.cerebellum_addr, sim_addr=robot.sim_addr, rate_limit_per_min=0,
                       alerts_token=ALERTS_TOKEN)
    yield g
    g.proc.stop()


@pytest.fixture(scope="module")
def dead_addr() -> str:
    """An address where nothing listens (connection refused)."""
    return f"127.0.0.1:{free_port()}"


@pytest.fixture(scope="module")
def silent_addr() -> Iterator[str]:
    """An address that accepts TCP connections and never answers (a hung upstream)."""
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(16)
    conns: list[socket.socket] = []
    stop = threading.Event()

    def accept() -> None:
        srv.settimeout(0.2)
        while not stop.is_set():
            try:
                conns.append(srv.accept()[0])
            except OSError:
                continue

    t = threading.Thread(target=accept, daemon=True)
    t.start()
    yield f"127.0.0.1:{srv.getsockname()[1]}"
    stop.set()
    t.join(2)
    for c in conns:
        c.close()
    srv.close()
