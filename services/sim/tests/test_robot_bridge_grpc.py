"""`cerebra-robot-bridge` over loopback gRPC: a real bridge process serving `--robot.type=cerebra_sim_arm`
(real robosuite), its refusals at start-up, and what a real (joint-space) robot gets, shown with an
in-process bridge over a stand-in of LeRobot's SO-100 follower (no hardware here)."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import threading
import urllib.request
from collections.abc import Iterator
from concurrent import futures
from pathlib import Path
from typing import Any

import cv2
import grpc
import numpy as np
import pytest
from grpc_health.v1 import health_pb2, health_pb2_grpc
from lerobot.robots.robot import Robot
from lerobot.utils.errors import DeviceNotConnectedError

from cerebra.cli.procs import cerebellum_process
from cerebra.common.arm import ARM
from cerebra.common.net import free_port
from cerebra.common.polling import wait_until
from cerebra.common.procs import ServiceProcess, console_script, grpc_ok, http_ok
from cerebra.sim.robot import metrics
from cerebra.sim.robot.bridge import BridgeServicer, require_calibrated
from cerebra.sim.robot.link import RobotLink
from cerebra.sim.robot.settings import parse_robot_config
from cerebra.testsupport.cli import expect_exit_2
from cerebra.testsupport.metrics import selector, value
from cerebra.v1 import cerebellum_pb2, cerebellum_pb2_grpc, sim_pb2, sim_pb2_grpc

WIDTH, HEIGHT = 64, 48


@pytest.fixture(scope="module")
def bridge(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[ServiceProcess, str, Path]]:
    tmp = tmp_path_factory.mktemp("bridge")
    port, mport = free_port(), free_port()
    addr = f"127.0.0.1:{port}"
    log = (tmp / "bridge.log").open("w")
    svc = ServiceProcess("bridge", [console_script("cerebra-robot-bridge"), "--host", "127.0.0.1",
                                    "--grpc-port", str(port), "--metrics-port", str(mport),
                                    "--robot.type=cerebra_sim_arm", f"--robot.camera_width={WIDTH}",
                                    f"--robot.camera_height={HEIGHT}", f"--robot.calibration_dir={tmp}"],
                         env={"MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}, ready=lambda: grpc_ok(addr), log=log)
    svc.start().wait_ready(180)
    yield svc, addr, tmp / "bridge.log"
    svc.stop()
    log.close()


@pytest.fixture(scope="module")
def stub(bridge: tuple[ServiceProcess, str, Path]) -> Iterator[sim_pb2_grpc.SimStub]:
    channel = grpc.insecure_channel(bridge[1])
    yield sim_pb2_grpc.SimStub(channel)
    channel.close()


def observation_after(stub: sim_pb2_grpc.SimStub, seq: int) -> sim_pb2.Observation:
    """The first observation published after `seq` (read from the robot after everything acked by then)."""
    call = stub.StreamObservations(sim_pb2.StreamObservationsRequest(), timeout=60)
    try:
        return next(o for o in call if o.seq > seq)
    finally:
        call.cancel()


def act(stub: sim_pb2_grpc.SimStub, *values: float) -> sim_pb2.ActionAck:
    return stub.SendAction(sim_pb2.ActionVector(values=list(values)))


def state(obs: sim_pb2.Observation, name: str) -> float:
    return obs.state.values[list(obs.state.names).index(name)]


def test_the_spec_is_built_from_the_robots_features(stub: sim_pb2_grpc.SimStub) -> None:
    spec = stub.GetRobotSpec(sim_pb2.GetRobotSpecRequest())
    assert (spec.kind, spec.name) == ("arm", "cerebra_sim_arm")
    assert spec.action.dim == 7 and list(spec.action.names) == list(ARM.action_names)
    assert list(spec.action.low) == [-1.0] * 7 and list(spec.action.high) == [1.0] * 7
    assert spec.action.control_period_s == pytest.approx(0.05)
    assert list(spec.state_names) == list(ARM.state_names)
    assert [(c.name, c.width, c.height) for c in spec.cameras] == [(c, WIDTH, HEIGHT) for c in ARM.camera_names]
    assert list(spec.scenarios) == list(ARM.scenarios)


def test_health_is_serving_once_the_robot_is_connected(bridge: tuple[ServiceProcess, str, Path]) -> None:
    with grpc.insecure_channel(bridge[1]) as channel:
        health = health_pb2_grpc.HealthStub(channel)
        for service in ("", "cerebra.v1.Sim"):
            resp = health.Check(health_pb2.HealthCheckRequest(service=service), timeout=5)
            assert resp.status == health_pb2.HealthCheckResponse.SERVING
    metrics_port = bridge[0].argv[bridge[0].argv.index("--metrics-port") + 1]
    assert http_ok(f"http://127.0.0.1:{metrics_port}/readyz")
    assert metric(bridge, "cerebra_sim_observations_published_total") > 0  # the sim's dashboards still read


def test_the_stream_carries_named_upright_frames_and_the_state(stub: sim_pb2_grpc.SimStub) -> None:
    stub.Reset(sim_pb2.ResetRequest(scenario="lift", seed=4))
    call = stub.StreamObservations(sim_pb2.StreamObservationsRequest(), timeout=60)
    obs = [next(call) for _ in range(3)]  # it streams with no action at all (realtime)
    call.cancel()
    assert [o.seq for o in obs] == sorted({o.seq for o in obs})
    last = obs[-1]
    assert list(last.state.names) == list(ARM.state_names) and all(map(math.isfinite, last.state.values))
    assert [f.name for f in last.frames] == list(ARM.camera_names)
    for f in last.frames:
        img = cv2.imdecode(np.frombuffer(f.jpeg, np.uint8), cv2.IMREAD_GRAYSCALE)
        assert img is not None and img.shape == (HEIGHT, WIDTH) and (f.width, f.height) == (WIDTH, HEIGHT)
    agent = cv2.imdecode(np.frombuffer(last.frames[0].jpeg, np.uint8), cv2.IMREAD_GRAYSCALE)
    assert agent is not None and agent[HEIGHT // 2:].mean() > agent[: HEIGHT // 2].mean() + 40  # the white table below: upright
    bare = stub.StreamObservations(sim_pb2.StreamObservationsRequest(omit_image=True), timeout=60)
    first = next(bare)
    bare.cancel()
    assert not first.frames and len(first.state.values) == 9


def test_send_action_round_trip_moves_the_arm(stub: sim_pb2_grpc.SimStub) -> None:
    reset = stub.Reset(sim_pb2.ResetRequest(scenario="lift", seed=0))
    start = observation_after(stub, 0)
    assert start.episode_id == reset.episode_id and reset.arena.time_limit_s == ARM.time_limit_s["lift"]
    ack = act(stub, 0, 0, 2.0, 0, 0, 0, 0)
    assert list(ack.values) == [0, 0, 1.0, 0, 0, 0, 0] and ack.clipped
    for _ in range(4):
        ack = act(stub, 0, 0, 1.0, 0, 0, 0, 0)
        assert not ack.clipped
    later = observation_after(stub, ack.seq)
    assert state(later, "eef_z") > state(start, "eef_z") + 0.05  # five steps up, at most 5 cm each
    truth = stub.GetGroundTruth(sim_pb2.GetGroundTruthRequest())  # the sim arm has privileged state
    assert truth.episode_id == reset.episode_id and truth.eef_position.z == pytest.approx(state(later, "eef_z"))
    assert truth.steps == 5 and truth.workspace_violation_steps == 0  # the sim's episode counters


def metric(bridge: tuple[ServiceProcess, str, Path], series: str) -> float:
    """A series ('name{label="v"}') of the bridge's /metrics; a missing one fails."""
    port = bridge[0].argv[bridge[0].argv.index("--metrics-port") + 1]
    text = urllib.request.urlopen(f"http://127.0.0.1:{port}/metrics", timeout=5).read().decode()
    name, labels = selector(series)
    return value(text, name, **labels)


def test_bad_input_gets_the_sims_codes_and_the_bridge_keeps_serving(bridge: tuple[ServiceProcess, str, Path],
                                                                    stub: sim_pb2_grpc.SimStub) -> None:
    stub.Reset(sim_pb2.ResetRequest(scenario="lift", seed=2))
    invalid = 'cerebra_robot_bridge_actions_total{result="invalid"}'
    before = metric(bridge, invalid)
    for values, needle in (([0.0] * 6, "7 values"), ([0.0] * 8, "7 values"),
                           ([0, 0, math.nan, 0, 0, 0, 0], "finite"), ([math.inf] + [0.0] * 6, "finite")):
        with pytest.raises(grpc.RpcError) as err:
            stub.SendAction(sim_pb2.ActionVector(values=values))
        assert err.value.code() == grpc.StatusCode.INVALID_ARGUMENT and needle in (err.value.details() or "")
    assert metric(bridge, invalid) == before + 4  # counted for the operator
    with pytest.raises(grpc.RpcError) as err:
        stub.SendTwist(sim_pb2.Twist(linear_x=0.1))
    assert err.value.code() == grpc.StatusCode.FAILED_PRECONDITION and "SendAction" in (err.value.details() or "")
    with pytest.raises(grpc.RpcError) as err:
        stub.Reset(sim_pb2.ResetRequest(scenario="stage1"))
    assert err.value.code() == grpc.StatusCode.INVALID_ARGUMENT
    assert not act(stub, 0, 0, 0, 0, 0, 0, 0).clipped


def test_the_cerebellum_drives_the_arm_through_the_bridge(bridge: tuple[ServiceProcess, str, Path]) -> None:
    """The rest of the stack needs nothing but the address: a real cerebellum (no brain: it holds) on it."""
    sent = 'cerebra_robot_bridge_actions_total{result="ok"}'
    before = metric(bridge, sent)
    svc, addr, _ = cerebellum_process(sim_addr=bridge[1], brain_url="", brain_hz=1.0, lockstep=False)
    svc.start().wait_ready(180)
    try:
        with grpc.insecure_channel(addr) as channel:
            status = cerebellum_pb2_grpc.CerebellumStub(channel).GetStatus(cerebellum_pb2.GetStatusRequest(),
                                                                           timeout=10)
        assert status.robot_kind == "arm"
        wait_until(lambda: metric(bridge, sent) > before, 60, "the cerebellum's actions at the robot")
    finally:
        assert svc.stop() == 0


def test_sigterm_ends_the_streams_and_disconnects_the_robot(bridge: tuple[ServiceProcess, str, Path],
                                                            stub: sim_pb2_grpc.SimStub) -> None:
    svc, _, log = bridge
    call = stub.StreamObservations(sim_pb2.StreamObservationsRequest(omit_image=True), timeout=60)
    next(call)
    ended = threading.Event()

    def drain() -> None:
        for _ in call:
            pass
        ended.set()

    threading.Thread(target=drain, daemon=True).start()
    svc.signal(signal.SIGTERM)
    assert svc.proc is not None and svc.proc.wait(30) == 0
    assert ended.wait(30)  # the open stream finished
    assert "cerebra_sim_arm disconnected" in log.read_text()


# --- start-up refusals --------------------------------------------------------------------------
def test_bad_flags_exit_2() -> None:
    expect_exit_2("cerebra-robot-bridge", ["--grpc-port", "0", "--metrics-port", "0"], must_say=["--robot.type"], timeout_s=300)
    expect_exit_2("cerebra-robot-bridge", ["--fps", "-1", "--robot.type=cerebra_sim_arm"], must_say=["fps"], timeout_s=300)
    expect_exit_2("cerebra-robot-bridge", ["--grpc-port", "0", "--metrics-port", "0", "--robot.type=so100_follower"],
                  must_say=["Missing required field(s) `port`"], timeout_s=300)  # lerobot's own check


def test_robot_settings_are_checked_by_its_config() -> None:
    for flags, say in ((["--robot.scenario=stage1"], "scenario must be one of"),
                       (["--robot.camera_width=8"], "camera_width")):
        with pytest.raises(SystemExit) as exit_:
            parse_robot_config(["--robot.type=cerebra_sim_arm", *flags])
        assert exit_.value.code == 2, say


def test_a_robot_it_cannot_reach_exits_1_and_says_why(tmp_path: Path) -> None:
    proc = subprocess.run([console_script("cerebra-robot-bridge"), "--host", "127.0.0.1", "--grpc-port", "0",
                           "--metrics-port", "0", "--robot.type=so100_follower", "--robot.port=/dev/cerebra-none",
                           f"--robot.calibration_dir={tmp_path}"], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 1 and "cannot connect so100_follower" in proc.stderr, proc.stderr[-2000:]
    assert "Traceback" not in proc.stderr


# --- a real (joint-space) robot -----------------------------------------------------------------
class FollowerStandIn(Robot):
    """LeRobot's SO-100 follower as documented (lerobot.robots.so_follower), without a motors bus:
    `<joint>.pos` features and one camera; `send_action` caps each goal to `max_relative_target` of the
    present position and returns what it sent; the joints then read the goal. No sim hooks. `gate`, when
    set, holds `send_action` until it opens (a bus write that takes long, e.g. retries on a noisy bus)."""

    name = "so_follower"
    joints = ("shoulder_pan", "shoulder_lift", "elbow_flex", "wrist_flex", "wrist_roll", "gripper")
    max_relative_target = 10.0

    def __init__(self, calibration_dir: Path) -> None:
        from lerobot.robots.so_follower import SO100FollowerConfig

        super().__init__(SO100FollowerConfig(port="/dev/null", id="stand_in", calibration_dir=calibration_dir))
        self.present = dict.fromkeys((f"{j}.pos" for j in self.joints), 0.0)
        self.sent: list[dict[str, float]] = []
        self.connected = False
        self.gate: threading.Event | None = None
        self.calibrated = True
        self.busy = threading.Event()

    observation_features = property(lambda self: {**dict.fromkeys(self.present, float), "front": (48, 64, 3)})
    action_features = property(lambda self: dict.fromkeys(self.present, float))
    is_connected = property(lambda self: self.connected)
    is_calibrated = property(lambda self: self.calibrated)

    def connect(self, calibrate: bool = True) -> None:
        self.connected = True

    def calibrate(self) -> None: ...
    def configure(self) -> None: ...

    def get_observation(self) -> dict[str, Any]:
        if not self.connected:
            raise DeviceNotConnectedError()
        return {**self.present, "front": np.full((48, 64, 3), 128, np.uint8)}

    def send_action(self, action: dict[str, Any]) -> dict[str, Any]:
        if not self.connected:
            raise DeviceNotConnectedError()
        self.busy.set()
        if self.gate is not None:
            self.gate.wait(30)
        cap = self.max_relative_target
        goal = {k: min(max(v, self.present[k] - cap), self.present[k] + cap) for k, v in action.items()}
        self.sent.append(goal)
        self.present.update(goal)
        return goal

    def disconnect(self) -> None:
        self.connected = False


@pytest.fixture
def joint_bridge(tmp_path: Path) -> Iterator[tuple[sim_pb2_grpc.SimStub, FollowerStandIn]]:
    robot = FollowerStandIn(tmp_path)
    robot.connect()
    link = RobotLink(robot, "so100_follower", 0.05, 80)
    link.start()
    servicer = BridgeServicer()
    servicer.attach(link)
    server = grpc.server(futures.ThreadPoolExecutor(4))
    sim_pb2_grpc.add_SimServicer_to_server(servicer, server)
    port = server.add_insecure_port("127.0.0.1:0")
    server.start()
    channel = grpc.insecure_channel(f"127.0.0.1:{port}")
    yield sim_pb2_grpc.SimStub(channel), robot
    channel.close()
    server.stop(0).wait()
    link.stop()
    assert not robot.is_connected  # the bridge's shutdown disconnects the robot


def test_a_joint_robot_gets_a_joint_space_spec_and_its_own_clipping(
        joint_bridge: tuple[sim_pb2_grpc.SimStub, FollowerStandIn]) -> None:
    stub, robot = joint_bridge
    spec = stub.GetRobotSpec(sim_pb2.GetRobotSpecRequest())
    names = [f"{j}.pos" for j in FollowerStandIn.joints]
    assert (spec.kind, spec.name, list(spec.action.names), list(spec.state_names)) == (
        "arm", "so100_follower", names, names)
    assert [(c.name, c.width, c.height) for c in spec.cameras] == [("front", 64, 48)] and not spec.scenarios
    ack = stub.SendAction(sim_pb2.ActionVector(values=[30.0, 5.0, 0, 0, 0, 0]))
    assert list(ack.values) == [10.0, 5.0, 0, 0, 0, 0] and ack.clipped  # the robot's max_relative_target
    later = observation_after(stub, ack.seq)
    assert state(later, "shoulder_pan.pos") == 10.0 and [f.name for f in later.frames] == ["front"]


def test_a_real_robot_has_no_ground_truth_and_reset_does_not_move_it(
        joint_bridge: tuple[sim_pb2_grpc.SimStub, FollowerStandIn]) -> None:
    stub, robot = joint_bridge
    with pytest.raises(grpc.RpcError) as err:
        stub.GetGroundTruth(sim_pb2.GetGroundTruthRequest())
    assert err.value.code() == grpc.StatusCode.FAILED_PRECONDITION and "real robot" in (err.value.details() or "")
    first = stub.GetArena(sim_pb2.GetArenaRequest()).episode_id
    reset = stub.Reset(sim_pb2.ResetRequest(seed=3))
    assert reset.episode_id != first and robot.sent == []  # a new episode id and clock; nothing sent
    assert observation_after(stub, 0).episode_id == reset.episode_id
    with pytest.raises(grpc.RpcError) as err:
        stub.Reset(sim_pb2.ResetRequest(scenario="lift"))
    assert err.value.code() == grpc.StatusCode.INVALID_ARGUMENT


def dropped_actions() -> float:
    return metrics.ACTIONS.labels(result="dropped")._value.get()  # this process's bridge metrics


def test_an_action_whose_caller_gave_up_is_never_sent_late(
        joint_bridge: tuple[sim_pb2_grpc.SimStub, FollowerStandIn]) -> None:
    stub, robot = joint_bridge
    robot.gate = threading.Event()
    dropped = dropped_actions()
    first = stub.SendAction.future(sim_pb2.ActionVector(values=[1.0, 0, 0, 0, 0, 0]), timeout=60)
    assert robot.busy.wait(30)  # the robot is taking the first action
    with pytest.raises(grpc.RpcError) as err:
        stub.SendAction(sim_pb2.ActionVector(values=[5.0, 0, 0, 0, 0, 0]), timeout=0.2)
    assert err.value.code() == grpc.StatusCode.DEADLINE_EXCEEDED  # the caller gave up on the second
    robot.gate.set()
    assert first.result().values[0] == 1.0
    wait_until(lambda: dropped_actions() == dropped + 1, 30, "the second action to be dropped")
    assert [goal["shoulder_pan.pos"] for goal in robot.sent] == [1.0]  # the late one never reached the robot


def test_a_robot_that_drops_off_its_bus_answers_unavailable(
        joint_bridge: tuple[sim_pb2_grpc.SimStub, FollowerStandIn]) -> None:
    stub, robot = joint_bridge
    robot.connected = False  # e.g. the USB cable pulled: LeRobot's robots raise DeviceNotConnectedError
    with pytest.raises(grpc.RpcError) as err:
        stub.SendAction(sim_pb2.ActionVector(values=[1.0, 0, 0, 0, 0, 0]))
    assert err.value.code() == grpc.StatusCode.UNAVAILABLE and "did not take" in (err.value.details() or "")
    robot.connected = True
    assert stub.SendAction(sim_pb2.ActionVector(values=[1.0, 0, 0, 0, 0, 0])).values[0] == 1.0


def test_an_uncalibrated_robot_is_refused_and_let_go(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    robot = FollowerStandIn(tmp_path)
    robot.connect()
    require_calibrated(robot, "so100_follower", "stand_in")  # calibrated: nothing happens
    assert robot.is_connected
    robot.calibrated = False  # motors without the calibration file's values
    with pytest.raises(SystemExit) as exit_:
        require_calibrated(robot, "so100_follower", "stand_in")
    assert exit_.value.code == 2 and not robot.is_connected
    assert "lerobot-calibrate --robot.type=so100_follower" in caplog.text
