"""The arm in realtime: paced observations without any client action, and the 0.5 s action watchdog."""

from __future__ import annotations

import os
import re
import time
import urllib.request
from collections.abc import Iterator

import grpc
import pytest

from cerebra.common.net import free_port
from cerebra.common.procs import ServiceProcess, console_script, grpc_ok
from cerebra.v1 import sim_pb2, sim_pb2_grpc


@pytest.fixture(scope="module")
def arm_rt() -> Iterator[tuple[sim_pb2_grpc.SimStub, str]]:
    port, mport = free_port(), free_port()
    addr = f"127.0.0.1:{port}"
    svc = ServiceProcess("sim-arm-rt", [console_script("cerebra-sim"), "--host", "127.0.0.1", "--grpc-port",
                                        str(port), "--metrics-port", str(mport), "--clock", "realtime",
                                        "--scenario", "lift", "--arm-camera-width", "64",
                                        "--arm-camera-height", "64"],
                         env={"MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}, ready=lambda: grpc_ok(addr))
    svc.start().wait_ready(180)
    channel = grpc.insecure_channel(addr)
    yield sim_pb2_grpc.SimStub(channel), f"http://127.0.0.1:{mport}/metrics"
    channel.close()
    assert svc.stop() == 0


def watchdog_stops(url: str) -> float:
    text = urllib.request.urlopen(url, timeout=5).read().decode()
    m = re.search(r"^cerebra_sim_watchdog_stops_total (\S+)$", text, re.M)
    return float(m.group(1)) if m else 0.0


def truth_after(stub: sim_pb2_grpc.SimStub, sim_time: float) -> sim_pb2.GroundTruth:
    """The ground truth once the sim has passed `sim_time` (ground truth is current; a stream may lag)."""
    deadline = time.monotonic() + 60
    while (g := stub.GetGroundTruth(sim_pb2.GetGroundTruthRequest())).sim_time < sim_time:
        assert time.monotonic() < deadline, f"sim time stuck at {g.sim_time}"
        time.sleep(0.05)
    return g


def eef_z(obs: sim_pb2.Observation) -> float:
    return obs.state.values[list(obs.state.names).index("eef_z")]


def test_realtime_runs_on_its_own_and_the_watchdog_holds_the_pose(arm_rt: tuple[sim_pb2_grpc.SimStub, str]) -> None:
    stub, metrics_url = arm_rt
    stub.Reset(sim_pb2.ResetRequest(scenario="lift", seed=0))
    stream = stub.StreamObservations(sim_pb2.StreamObservationsRequest(omit_image=True))
    first = next(stream)
    assert not first.frames and len(first.state.values) == 9  # omit_image leaves the named frames out too
    later = next(o for o in stream if o.sim_time >= first.sim_time + 0.2)  # time passes with no action at all
    assert round(later.sim_time / 0.05, 6).is_integer()  # whole 50 ms control steps
    z0 = eef_z(later)
    before = watchdog_stops(metrics_url)
    ack = stub.SendAction(sim_pb2.ActionVector(values=[0, 0, 1.0, 0, 0, 0, 0]))  # one action, then silence
    assert not ack.clipped
    deadline = time.monotonic() + 60
    while watchdog_stops(metrics_url) <= before:
        assert time.monotonic() < deadline, "the watchdog never replaced the stale action"
        time.sleep(0.1)
    stream.cancel()
    held = truth_after(stub, truth_after(stub, 0.0).sim_time + 0.25)
    settled = truth_after(stub, held.sim_time + 0.25)
    assert held.eef_position.z > z0 + 0.005  # the action (applied at least once, however late) moved the arm up...
    assert abs(settled.eef_position.z - held.eef_position.z) < 0.003  # ...and the zero action holds it there
