"""The arm over loopback gRPC: a real `cerebra-sim --scenario lift` (robosuite + MuJoCo) in lockstep.

One server for the whole module (building a robosuite task takes seconds); every test resets it.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterator
from typing import Any

import cv2
import grpc
import numpy as np
import pytest

from cerebra.cli.arm_expert import Phase, lift_action
from cerebra.common.arm import ARM
from cerebra.common.net import free_port
from cerebra.common.procs import ServiceProcess, console_script, grpc_ok
from cerebra.v1 import sim_pb2, sim_pb2_grpc

WIDTH, HEIGHT = 128, 96  # not square, so a swapped width/height shows


@pytest.fixture(scope="module")
def arm() -> Iterator[sim_pb2_grpc.SimStub]:
    addr = f"127.0.0.1:{free_port()}"
    svc = ServiceProcess("sim-arm", [console_script("cerebra-sim"), "--host", "127.0.0.1",
                                     "--grpc-port", addr.rsplit(":", 1)[1], "--metrics-port", "0",
                                     "--clock", "lockstep", "--scenario", "lift",
                                     "--arm-camera-width", str(WIDTH), "--arm-camera-height", str(HEIGHT)],
                         env={"MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}, ready=lambda: grpc_ok(addr))
    svc.start().wait_ready(180)
    channel = grpc.insecure_channel(addr)
    yield sim_pb2_grpc.SimStub(channel)
    channel.close()
    assert svc.stop() == 0


def latest(stub: sim_pb2_grpc.SimStub) -> sim_pb2.Observation:
    """The latest observation: a new subscriber gets it at once."""
    call = stub.StreamObservations(sim_pb2.StreamObservationsRequest())
    obs = next(iter(call))
    call.cancel()
    return obs


def gt(stub: sim_pb2_grpc.SimStub) -> sim_pb2.GroundTruth:
    return stub.GetGroundTruth(sim_pb2.GetGroundTruthRequest())


def act(stub: sim_pb2_grpc.SimStub, *values: float) -> sim_pb2.ActionAck:
    return stub.SendAction(sim_pb2.ActionVector(values=list(values)))


def cube(g: sim_pb2.GroundTruth) -> tuple[float, float, float]:
    p = next(o.position for o in g.objects if o.name == "cube")
    return (p.x, p.y, p.z)


def test_robot_spec_describes_the_panda(arm: sim_pb2_grpc.SimStub) -> None:
    spec = arm.GetRobotSpec(sim_pb2.GetRobotSpecRequest())
    assert (spec.kind, spec.name) == ("arm", "panda")
    assert spec.action.dim == 7 and list(spec.action.names) == list(ARM.action_names)
    assert list(spec.action.low) == [-1.0] * 7 and list(spec.action.high) == [1.0] * 7
    assert spec.action.control_period_s == pytest.approx(0.05)
    assert list(spec.state_names) == list(ARM.state_names) and len(spec.state_names) == 9
    assert [(c.name, c.width, c.height) for c in spec.cameras] == [
        ("agentview", WIDTH, HEIGHT), ("robot0_eye_in_hand", WIDTH, HEIGHT)]
    assert list(spec.scenarios) == ["lift", "stack", "pick_place_can"]


def test_mobile_base_answers_the_spec_and_takes_a_2d_action(lockstep_sim: Any) -> None:
    stub = lockstep_sim.stub()
    spec = stub.GetRobotSpec(sim_pb2.GetRobotSpecRequest())
    assert (spec.kind, spec.name) == ("mobile_base", "turtlebot3_waffle")
    assert list(spec.action.names) == ["linear_x", "angular_z"]
    assert list(spec.action.high) == [0.26, 1.82] and list(spec.action.low) == [-0.26, -1.82]
    assert spec.action.control_period_s == pytest.approx(0.1)
    assert [(c.name, c.width, c.height) for c in spec.cameras] == [("front", 320, 240)]
    stub.Reset(sim_pb2.ResetRequest(scenario="stage1", seed=1))
    assert latest(stub).frame.name == "front"
    ack = stub.SendAction(sim_pb2.ActionVector(values=[0.5, 0.0]))
    assert list(ack.values) == [0.26, 0.0] and ack.clipped and ack.sim_time == pytest.approx(0.1)
    with pytest.raises(grpc.RpcError) as err:
        stub.SendAction(sim_pb2.ActionVector(values=[0.1] * 7))
    assert err.value.code() == grpc.StatusCode.INVALID_ARGUMENT and "2 values" in (err.value.details() or "")


def test_reset_publishes_a_first_observation_with_named_frames_and_state(arm: sim_pb2_grpc.SimStub) -> None:
    reset = arm.Reset(sim_pb2.ResetRequest(scenario="lift", seed=1))
    assert reset.arena.scenario == "lift" and reset.arena.control_period_s == pytest.approx(0.05)
    obs = latest(arm)
    assert obs.episode_id == reset.episode_id and obs.sim_time == 0.0
    assert [f.name for f in obs.frames] == ["agentview", "robot0_eye_in_hand"]
    assert list(obs.state.names) == list(ARM.state_names) and len(obs.state.values) == 9
    ack = act(arm, 0, 0, 0, 0, 0, 0, 0)
    assert ack.sim_time == pytest.approx(0.05) and ack.seq == obs.seq + 1 and not ack.clipped
    assert latest(arm).seq == ack.seq


def test_same_seed_same_episode_bit_for_bit(arm: sim_pb2_grpc.SimStub) -> None:
    def episode(seed: int) -> tuple[tuple[float, float, float], list[bytes], list[float]]:
        arm.Reset(sim_pb2.ResetRequest(scenario="lift", seed=seed))
        start = cube(gt(arm))
        for _ in range(3):
            act(arm, 0.3, -0.2, -0.4, 0, 0, 0.1, 1)
        obs = latest(arm)
        return start, [f.jpeg for f in obs.frames], list(obs.state.values)

    a, b, c = episode(7), episode(7), episode(8)
    assert a == b
    assert math.dist(a[0], c[0]) > 1e-4  # another seed places the cube elsewhere


def test_bad_actions_are_rejected_and_the_sim_keeps_serving(arm: sim_pb2_grpc.SimStub) -> None:
    arm.Reset(sim_pb2.ResetRequest(scenario="lift", seed=2))
    for values, needle in (([0.0] * 6, "7 values"), ([0.0] * 8, "7 values"),
                           ([0, 0, math.nan, 0, 0, 0, 0], "finite"), ([math.inf] + [0.0] * 6, "finite")):
        with pytest.raises(grpc.RpcError) as err:
            arm.SendAction(sim_pb2.ActionVector(values=values))
        assert err.value.code() == grpc.StatusCode.INVALID_ARGUMENT and needle in (err.value.details() or "")
    assert act(arm, 0, 0, 0, 0, 0, 0, 0).sim_time == pytest.approx(0.05)  # nothing was applied before
    with pytest.raises(grpc.RpcError) as err:
        arm.SendTwist(sim_pb2.Twist(linear_x=0.1))
    assert err.value.code() == grpc.StatusCode.FAILED_PRECONDITION and "SendAction" in (err.value.details() or "")
    with pytest.raises(grpc.RpcError) as err:
        arm.Reset(sim_pb2.ResetRequest(scenario="stage1"))
    assert err.value.code() == grpc.StatusCode.INVALID_ARGUMENT


def test_out_of_bounds_action_is_clipped_and_reported(arm: sim_pb2_grpc.SimStub) -> None:
    arm.Reset(sim_pb2.ResetRequest(scenario="lift", seed=3))
    ack = act(arm, 2.0, -3.0, 0.5, 0, 0, 0, -1.5)
    assert list(ack.values) == [1.0, -1.0, 0.5, 0.0, 0.0, 0.0, -1.0] and ack.clipped


def test_images_are_upright_and_of_the_configured_size(arm: sim_pb2_grpc.SimStub) -> None:
    arm.Reset(sim_pb2.ResetRequest(scenario="lift", seed=4))
    frames = {f.name: f for f in latest(arm).frames}
    for f in frames.values():
        img = cv2.imdecode(np.frombuffer(f.jpeg, np.uint8), cv2.IMREAD_GRAYSCALE)
        assert img is not None and img.shape == (HEIGHT, WIDTH) and (f.width, f.height) == (WIDTH, HEIGHT)
    agent = cv2.imdecode(np.frombuffer(frames["agentview"].jpeg, np.uint8), cv2.IMREAD_GRAYSCALE)
    assert agent is not None
    # agentview looks down at the white table from the front: table below, robot and floor above.
    assert agent[HEIGHT // 2:].mean() > agent[: HEIGHT // 2].mean() + 40


def test_scripted_expert_lifts_the_cube(arm: sim_pb2_grpc.SimStub) -> None:
    for seed in (11, 12, 13):
        arm.Reset(sim_pb2.ResetRequest(scenario="lift", seed=seed))
        phase, g = Phase(), gt(arm)
        assert not g.task_success
        for _ in range(120):
            values, phase = lift_action((g.eef_position.x, g.eef_position.y, g.eef_position.z), cube(g), phase)
            act(arm, *values)
            g = gt(arm)
            if g.task_success and phase.name == "lift":
                break
        assert g.task_success, f"seed {seed}: cube at {cube(g)}"
        assert not g.table_contacts and g.eef_in_workspace


def test_driving_the_hand_into_the_table_reports_a_contact(arm: sim_pb2_grpc.SimStub) -> None:
    arm.Reset(sim_pb2.ResetRequest(scenario="lift", seed=0))
    for _ in range(10):  # away from the cube
        act(arm, 0, 0.6, 0, 0, 0, 0, 1)
    for _ in range(20):  # tilt the hand sideways
        act(arm, 0, 0, 0, 1, 0, 0, 1)
    assert not gt(arm).table_contacts
    seen: set[str] = set()
    for _ in range(40):
        act(arm, 0, 0, -1, 0, 0, 0, 1)
        seen.update(gt(arm).table_contacts)
    assert "gripper0_right_hand" in seen
    assert not any("finger" in name for name in seen)


def test_a_new_episode_starts_its_counters_at_zero(arm: sim_pb2_grpc.SimStub) -> None:
    arm.Reset(sim_pb2.ResetRequest(scenario="lift", seed=1))
    for _ in range(5):
        act(arm, 0, 0, -1, 0, 0, 0, 1)
    arm.Reset(sim_pb2.ResetRequest(scenario="lift", seed=1))
    g = gt(arm)
    assert (g.steps, g.workspace_violation_steps, g.table_contact_steps) == (0, 0, 0)
    assert g.task_success_time == -1.0
    assert not latest(arm).table_contacts


def test_normal_steps_are_counted_without_violations_or_contacts(arm: sim_pb2_grpc.SimStub) -> None:
    arm.Reset(sim_pb2.ResetRequest(scenario="lift", seed=2))
    for i in range(12):
        act(arm, 0.2 * math.sin(i), 0.2 * math.cos(i), 0, 0, 0, 0, -1)
        assert not latest(arm).table_contacts
    g = gt(arm)
    assert (g.steps, g.workspace_violation_steps, g.table_contact_steps) == (12, 0, 0)
    assert g.task_success_time == -1.0


def test_every_step_on_the_table_is_counted_and_its_observation_names_the_links(arm: sim_pb2_grpc.SimStub) -> None:
    arm.Reset(sim_pb2.ResetRequest(scenario="lift", seed=0))
    for _ in range(10):  # away from the cube
        act(arm, 0, 0.6, 0, 0, 0, 0, 1)
    for _ in range(20):  # tilt the hand sideways
        act(arm, 0, 0, 0, 1, 0, 0, 1)
    assert gt(arm).table_contact_steps == 0
    touching = 0
    for _ in range(40):
        act(arm, 0, 0, -1, 0, 0, 0, 1)
        obs, g = latest(arm), gt(arm)
        assert list(obs.table_contacts) == list(g.table_contacts)  # the same check, the same step
        touching += bool(obs.table_contacts)
    g = gt(arm)
    assert touching > 0 and g.table_contact_steps == touching
    assert g.steps == 70


def test_every_step_outside_the_workspace_is_counted(arm: sim_pb2_grpc.SimStub) -> None:
    arm.Reset(sim_pb2.ResetRequest(scenario="lift", seed=3))
    outside = 0
    for _ in range(45):  # sideways, past the box's side (y -0.45)
        act(arm, 0, -1, 0, 0, 0, 0, -1)
        outside += not gt(arm).eef_in_workspace
    for _ in range(45):  # and back into it
        act(arm, 0, 1, 0, 0, 0, 0, -1)
        outside += not gt(arm).eef_in_workspace
    g = gt(arm)
    assert outside > 0 and g.eef_in_workspace
    assert g.workspace_violation_steps == outside and g.table_contact_steps == 0


def test_the_first_success_time_and_its_step_are_kept(arm: sim_pb2_grpc.SimStub) -> None:
    arm.Reset(sim_pb2.ResetRequest(scenario="lift", seed=11))
    phase, g = Phase(), gt(arm)
    first: tuple[float, int] | None = None
    for _ in range(140):
        values, phase = lift_action((g.eef_position.x, g.eef_position.y, g.eef_position.z), cube(g), phase)
        act(arm, *values)
        g = gt(arm)
        if g.task_success and first is None:
            first = (g.sim_time, g.steps)
        if first is not None and g.steps >= first[1] + 5:
            break
    assert first is not None, "the expert did not lift the cube"
    assert g.task_success_time == pytest.approx(first[0])
    assert round(g.task_success_time / ARM.control_period_s) == first[1]
