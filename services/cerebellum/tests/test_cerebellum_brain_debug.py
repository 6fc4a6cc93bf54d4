"""The navigation request context (sensor_context version 2: scan_full + odometry pose) and the brain's
`debug` kept for GetBrainDebug (docs/CONTRACTS.md, cerebellum)."""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np
import pytest
from cerebellum_helpers import box, cast
from cerebellum_procs import brain_stats, cb_stub, run_episode, sim_stub, start_brain, start_cerebellum
from test_cerebellum_hardening import StandInBrain, cfg, no_wait

from cerebra.cerebellum.actions import Cmd
from cerebra.cerebellum.brain import MAX_DEBUG_BYTES, BrainResult, debug_json, parse_act_response
from cerebra.cerebellum.coordinator import BrainCoordinator
from cerebra.cerebellum.metrics import Metrics
from cerebra.cerebellum.navbrain import NavRequests
from cerebra.cerebellum.pose import Pose
from cerebra.cerebellum.scan import digest_scan
from cerebra.cerebellum.simlink import ObsRecord
from cerebra.common.polling import wait_until
from cerebra.v1 import cerebellum_pb2, sim_pb2

POSE = Pose(1.0, -0.5, 0.3, 0.0)


def record(t: float, episode: str = "ep", pose: Pose | None = POSE) -> ObsRecord:
    ranges = cast(box(-2, -2, 2, 2))
    ranges[10] = np.inf    # one ray without a hit
    scan = digest_scan(ranges, 0.0, math.radians(1), 0.12, 3.5, t)
    return ObsRecord(1, episode, t, t, scan, b"\xff\xd8 a jpeg", t - 0.05, 0.0, 0.0, pose=pose)


def coordinator(**kw: Any) -> tuple[BrainCoordinator, StandInBrain]:
    """A coordinator at 1 request/s on the loop clock, with a stand-in brain the test answers."""
    brain = StandInBrain()
    settings = cfg(brain_url="http://127.0.0.1:9", brain_hz=1.0, action_freshness_s=3.0, brain_timeout_s=2.0,
                   max_image_age_s=1.0, **kw)
    coord = BrainCoordinator(settings, Metrics(), lambda rec: rec.recv_mono, NavRequests(settings), parse_act_response,
                             client=brain)
    coord.set_instruction("explore")
    return coord, brain


def answer(brain: StandInBrain, debug: str) -> None:
    req = brain.requests[-1]
    brain.futures[-1].set_result(BrainResult(req.tag, req.started_at, 0.1, True, Cmd(0.1, 0.0), model="m",
                                             captured_at=req.captured_at, debug=debug))


# ---- the request ------------------------------------------------------------------------------------

def test_request_context_version_2_carries_every_ray_in_mm_and_the_odometry_pose():
    coord, brain = coordinator()
    coord.step(10.0, record(10.0), no_wait)
    ctx = brain.requests[-1].sensor_context
    assert ctx is not None and ctx["version"] == 2 and "scan" in ctx and "odom" in ctx
    full = ctx["scan_full"]
    assert (full["angle_min"], full["range_min"], full["range_max"]) == (0.0, 0.12, 3.5)
    assert full["angle_increment"] == pytest.approx(math.radians(1))
    assert len(full["ranges"]) == 360 and full["ranges"][10] is None
    assert full["ranges"][0] == pytest.approx(2.0, abs=1e-3) and full["ranges"][0] == round(full["ranges"][0], 3)
    assert ctx["pose"] == {"x": 1.0, "y": -0.5, "yaw": 0.3, "stamp": 0.0}
    json.dumps(ctx, allow_nan=False)   # plain JSON: no inf, no NaN


def test_without_send_full_scan_the_context_stays_version_1():
    coord, brain = coordinator(send_full_scan=False)
    coord.step(10.0, record(10.0), no_wait)
    ctx = brain.requests[-1].sensor_context
    assert ctx is not None and "scan" in ctx
    assert not {"version", "scan_full", "pose"} & set(ctx)


# ---- the answer's debug -------------------------------------------------------------------------------

def test_debug_is_compact_json_and_dropped_when_too_large_or_not_an_object():
    assert json.loads(debug_json({"debug": {"mode": "explore", "path": [[0, 1]]}})) == {"mode": "explore",
                                                                                       "path": [[0, 1]]}
    assert debug_json({"action": {}}) == ""
    assert debug_json({"debug": "a map"}) == ""
    assert debug_json({"debug": {"x": float("nan")}}) == ""
    assert debug_json({"debug": {"png_b64": "A" * MAX_DEBUG_BYTES}}) == ""


def test_latest_debug_is_kept_until_a_new_episode_and_answers_without_one_keep_it():
    coord, brain = coordinator()
    coord.step(10.0, record(10.0), no_wait)
    answer(brain, '{"mode":"explore"}')
    coord.step(10.1, record(10.1), no_wait)
    assert (coord.debug.json, coord.debug.episode_id, coord.debug.sim_time) == ('{"mode":"explore"}', "ep", 10.0)
    coord.step(11.2, record(11.2), no_wait)
    answer(brain, "")                       # an answer without debug: the last one stays
    coord.step(11.3, record(11.3), no_wait)
    assert coord.debug.json == '{"mode":"explore"}'
    coord.step(12.4, record(12.4), no_wait)
    coord.new_episode()                     # the request in flight belongs to the old episode
    answer(brain, '{"mode":"old"}')
    coord.step(0.1, record(0.1, "ep2"), no_wait)
    assert coord.debug.json == ""


# ---- closed loop: real sim, cerebellum process, stand-in brain ------------------------------------------

@pytest.fixture(scope="module")
def sim(shared_lockstep_sim):
    return shared_lockstep_sim   # the package's one lockstep sim (conftest)


def test_brain_sees_scan_and_pose_and_get_brain_debug_serves_its_answer_until_the_next_episode(sim):
    brain = start_brain("debug")
    cb = start_cerebellum(sim, brain, "--lockstep", "--brain-hz", "2")
    try:
        stub = cb_stub(cb)
        assert stub.GetBrainDebug(cerebellum_pb2.GetBrainDebugRequest()).json == ""
        run_episode(sim, cb, "stage2", 0, sim_seconds=2.0)
        truth = sim_stub(sim).GetGroundTruth(sim_pb2.GetGroundTruthRequest())
        d = stub.GetBrainDebug(cerebellum_pb2.GetBrainDebugRequest())
        stats = brain_stats(brain)
        ctx = stats["last_body"]["sensor_context"]
        assert ctx["version"] == 2 and len(ctx["scan_full"]["ranges"]) == 360
        dbg = json.loads(d.json)
        assert dbg["mode"] == "explore" and d.episode_id == truth.episode_id and 0 < d.sim_time <= truth.sim_time + 1e-6
        # The pose the brain echoed is the odometry pose of one of its requests (a later request may still
        # be in flight, and the robot has moved since the first), so it is not the start pose.
        assert dbg["pose"] in stats["poses"] and len(stats["poses"]) >= 2
        assert dbg["pose"] != stats["poses"][0]
        episode = sim_stub(sim).Reset(sim_pb2.ResetRequest(scenario="stage2", seed=1)).episode_id
        wait_until(lambda: stub.GetStatus(cerebellum_pb2.GetStatusRequest()).episode_id == episode, 30)
        d = stub.GetBrainDebug(cerebellum_pb2.GetBrainDebugRequest())
        assert (d.json, d.episode_id) == ("", episode)
    finally:
        cb.stop()
        brain.stop()


def test_a_debug_beyond_64_kb_is_not_kept_but_the_action_is_used(sim):
    brain = start_brain("bigdebug")
    cb = start_cerebellum(sim, brain, "--lockstep", "--brain-hz", "2")
    try:
        run_episode(sim, cb, "stage2", 0, sim_seconds=1.5)
        st = cb_stub(cb).GetStatus(cerebellum_pb2.GetStatusRequest())
        assert st.brain_outcomes["ok"] >= 2 and st.brain_model == "bigdebug"
        assert cb_stub(cb).GetBrainDebug(cerebellum_pb2.GetBrainDebugRequest()).json == ""
    finally:
        cb.stop()
        brain.stop()
