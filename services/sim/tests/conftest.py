"""Shared fixtures of the sim tests: a real `cerebra-sim` process on ephemeral ports."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import re
import shutil
import subprocess
import sys
import threading
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import grpc
import pytest

from cerebra.common.grpc_util import wait_for_serving
from cerebra.common.polling import deadline_scale
from cerebra.v1 import sim_pb2_grpc

_LISTEN = re.compile(r"gRPC listening on [^ ]+:(\d+) .* metrics on [^ ]+:(\d+)")


@dataclass
class SimProcess:
    proc: subprocess.Popen
    port: int
    metrics_port: int
    lines: list[str] = field(default_factory=list)

    @property
    def target(self) -> str:
        return f"127.0.0.1:{self.port}"

    def stub(self) -> sim_pb2_grpc.SimStub:
        return sim_pb2_grpc.SimStub(grpc.insecure_channel(self.target))


def _exe() -> list[str]:
    exe = Path(sys.executable).with_name("cerebra-sim")
    return [str(exe)] if exe.exists() else [shutil.which("cerebra-sim") or "cerebra-sim"]


def start_sim(*args: str, wait: bool = True) -> SimProcess:
    """Start `cerebra-sim` on ephemeral ports and parse them from its log (no port races)."""
    proc = subprocess.Popen([*_exe(), "--host", "127.0.0.1", "--grpc-port", "0", "--metrics-port", "0", *args],
                            stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True)
    assert proc.stderr is not None
    lines: list[str] = []
    for line in proc.stderr:
        lines.append(line)
        m = _LISTEN.search(line)
        if m:
            sim = SimProcess(proc, int(m.group(1)), int(m.group(2)), lines)
            break
    else:
        raise AssertionError("cerebra-sim exited before listening:\n" + "".join(lines))
    threading.Thread(target=lambda: lines.extend(proc.stderr or ()), daemon=True).start()
    if wait:
        wait_for_serving(sim.target, timeout_s=60 * deadline_scale())
    return sim


def stop_sim(sim: SimProcess) -> int:
    if sim.proc.poll() is None:
        sim.proc.terminate()
    try:
        return sim.proc.wait(timeout=15)
    except subprocess.TimeoutExpired:
        sim.proc.kill()
        raise


# The lockstep mobile-base sim is shared by the whole package (every test resets the episode it drives; a start
# is seconds). The realtime sim stays per module: shared, test_sim_grpc's realtime watchdog test failed when it
# ran after test_sim_lanes on the same sim. Scenario and arm sims differ between files.
@pytest.fixture(scope="session")
def lockstep_sim() -> Iterator[SimProcess]:
    sim = start_sim("--clock", "lockstep")
    yield sim
    stop_sim(sim)


@pytest.fixture(scope="module")
def realtime_sim() -> Iterator[SimProcess]:
    sim = start_sim("--clock", "realtime")
    yield sim
    stop_sim(sim)


@pytest.fixture(scope="module")
def stage2_sim() -> Iterator[SimProcess]:
    """A lockstep sim on a stage2 arena (fixed obstacles)."""
    sim = start_sim("--clock", "lockstep", "--scenario", "stage2", "--seed", "3")
    yield sim
    stop_sim(sim)


@pytest.fixture(scope="module")
def arm_sim() -> Iterator[SimProcess]:
    """A lockstep arm sim (lift) with small cameras."""
    sim = start_sim("--clock", "lockstep", "--scenario", "lift", "--arm-camera-width", "64", "--arm-camera-height", "64")
    yield sim
    stop_sim(sim)


class Launcher:
    start = staticmethod(start_sim)
    stop = staticmethod(stop_sim)


@pytest.fixture
def sim_launcher() -> Launcher:
    """start/stop helpers for tests that need their own process (test modules cannot import conftest)."""
    return Launcher()
