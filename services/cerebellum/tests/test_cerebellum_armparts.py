"""The arm loop's pure parts, without processes: the robot spec, the /act body, the answer check."""

from __future__ import annotations

import base64
import math

import pytest

from cerebra.cerebellum.armbrain import ArmRequests, parse_vector_response
from cerebra.cerebellum.armlink import ArmRecord, arm_record
from cerebra.cerebellum.brain import BadResponseError, ChunkLimits
from cerebra.cerebellum.robotspec import spec_from_proto
from cerebra.common.arm import ARM
from cerebra.v1 import sim_pb2

LIMITS = ChunkLimits(100, 0.01)


def arm_spec_proto(dim: int = 7, cameras=("agentview", "robot0_eye_in_hand")) -> sim_pb2.RobotSpec:
    names = [f"a{i}" for i in range(dim)]
    return sim_pb2.RobotSpec(kind="arm", name="panda", action=sim_pb2.ActionSpec(
        dim=dim, names=names, low=[-1.0] * dim, high=[1.0] * dim, control_period_s=0.05),
        state_names=list(ARM.state_names), cameras=[sim_pb2.CameraSpec(name=c) for c in cameras])


def test_sizes_names_and_rate_come_from_the_sims_spec():
    spec = spec_from_proto(arm_spec_proto(dim=4, cameras=("top",)))
    assert spec.action_dim == 4 and spec.camera_names == ("top",) and spec.control_hz == pytest.approx(20.0)


def answer(rows: list[list[float]]) -> dict:
    return {"action": {"values": rows[0]}, "actions": [{"values": r} for r in rows], "action_dt_s": 0.05, "model": "m"}


def test_an_arm_chunk_of_the_spec_dimension_is_accepted():
    action, chunk, dt, model = parse_vector_response(answer([[0.1] * 7, [0.2] * 7]), LIMITS, 7)
    assert action.values == (0.1,) * 7 and [c.values[0] for c in chunk] == [0.1, 0.2]
    assert dt == 0.05 and model == "m"


@pytest.mark.parametrize(("rows", "why"), [
    ([[0.1] * 6], "6 values"),
    ([[0.1] * 6 + [math.nan]], "not finite"),
    ([[0.1] * 6 + ["x"]], "not numbers"),
    ([[0.1] * 6 + [True]], "not numbers"),
])
def test_a_wrong_arm_answer_is_a_bad_answer(rows, why):
    with pytest.raises(BadResponseError, match=why):
        parse_vector_response(answer(rows), LIMITS, 7)


def test_a_mobile_base_answer_is_not_an_arm_action():
    with pytest.raises(BadResponseError):
        parse_vector_response({"action": {"linear_x": 0.1, "angular_z": 0.0}}, LIMITS, 7)


def test_a_chunk_beyond_the_limit_is_a_bad_answer():
    with pytest.raises(BadResponseError, match="more than"):
        parse_vector_response(answer([[0.0] * 7] * 101), LIMITS, 7)


def observation() -> sim_pb2.Observation:
    frames = [sim_pb2.CameraFrame(name=n, jpeg=n.encode(), stamp=1.0) for n in ("agentview", "robot0_eye_in_hand", "extra")]
    return sim_pb2.Observation(sim_time=1.0, seq=3, episode_id="ep", frames=frames, table_contacts=["robot0_link7"],
                               state=sim_pb2.StateVector(names=list(ARM.state_names), values=[0.5] * 9))


def test_the_act_body_carries_the_specs_cameras_and_the_state():
    spec = spec_from_proto(arm_spec_proto())
    body, age = ArmRequests(spec).body(arm_record(observation(), 0.0), "lift the cube", 0.0)
    assert body is not None and age == 0.0
    assert sorted(body["images"]) == ["agentview", "robot0_eye_in_hand"]
    assert base64.b64decode(body["images"]["agentview"]) == b"agentview"
    assert body["state"] == [0.5] * 9 and body["state_names"] == list(ARM.state_names)


def test_without_frames_no_request_goes_out():
    spec = spec_from_proto(arm_spec_proto())
    body, _ = ArmRequests(spec).body(ArmRecord(1, "ep", 0.0, 0.0, state=(0.0,) * 9), "lift", 0.0)
    assert body is None


def test_the_end_effector_is_read_by_name_not_by_position():
    rec = arm_record(observation(), 0.0)
    assert rec.table_contacts == ("robot0_link7",)
    shuffled = ArmRecord(1, "ep", 0.0, 0.0, state=(3.0, 1.0, 2.0), state_names=("eef_z", "eef_x", "eef_y"))
    assert shuffled.state_of(("eef_x", "eef_y", "eef_z")) == (1.0, 2.0, 3.0)
    assert ArmRecord(1, "ep", 0.0, 0.0, state=(1.0,), state_names=("q",)).state_of(("eef_x",)) is None
