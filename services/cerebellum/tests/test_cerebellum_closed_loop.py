"""Closed loop against the real `cerebra-sim` (lockstep) and real HTTP brain processes."""

from __future__ import annotations

import signal
import time

import grpc
import pytest
from cerebellum_procs import (
    brain_stats,
    cb_stub,
    metrics_text,
    run_episode,
    settled_status,
    sim_stub,
    start_brain,
    start_cerebellum,
)

from cerebra.common.polling import wait_until
from cerebra.testsupport.metrics import value
from cerebra.v1 import cerebellum_pb2, sim_pb2

EPISODES = [("stage1", 0), ("stage2", 1), ("stage2", 2)]


@pytest.fixture(scope="module")
def sim(shared_lockstep_sim):
    return shared_lockstep_sim   # the package's one lockstep sim (conftest)


def collisions(gt) -> list[str]:
    return [f"{getattr(c, 'with')}@{c.sim_time:.1f}s" for c in gt.collisions]


@pytest.mark.parametrize("mode", ["forward", "random", "charge"])
def test_reckless_brain_never_causes_a_collision(sim, mode):
    brain = start_brain(mode, seed=7)
    cb = start_cerebellum(sim, brain, "--lockstep")
    try:
        for scenario, seed in EPISODES:
            gt = run_episode(sim, cb, scenario, seed, sim_seconds=25.0)
            assert not gt.collisions, f"{mode} {scenario}/{seed}: {collisions(gt)}\n{cb.log()}"
            assert gt.path_length > 1.0, f"{mode} {scenario}/{seed}: the robot hardly moved"
        m = metrics_text(cb)
        assert value(m, "cerebra_cerebellum_decisions_total", source="brain") > 0
        assert value(m, "cerebra_cerebellum_safety_interventions_total") > 0
        assert brain_stats(brain)["max_in_flight"] == 1
    finally:
        cb.stop()
        brain.stop()


@pytest.mark.parametrize("mode,error", [("error", "HTTP 500"), ("garbage", "not JSON")])
def test_failing_brain_leaves_the_robot_on_fallback_and_safe(sim, mode, error):
    brain = start_brain(mode)
    cb = start_cerebellum(sim, brain, "--lockstep")
    try:
        gt = run_episode(sim, cb, "stage2", 3, sim_seconds=20.0)
        assert not gt.collisions, collisions(gt)
        assert gt.path_length > 0.3   # the fallback drives
        st = settled_status(cb)
        assert error in st.last_brain_error
        outcome = "http_500" if mode == "error" else "bad_answer"
        m = metrics_text(cb)
        assert value(m, "cerebra_cerebellum_decisions_total", source="brain") == 0
        assert value(m, "cerebra_cerebellum_decisions_total", source="fallback") > 50
        assert value(m, "cerebra_cerebellum_brain_failures_total", reason=outcome) == st.brain_failures
        assert value(m, "cerebra_cerebellum_brain_requests_total", outcome=outcome) == st.brain_failures
        assert dict(st.brain_outcomes) == {outcome: st.brain_failures}
        if mode == "error":
            # Backoff 1 s: retried about once per sim second, never more.
            assert 5 <= st.brain_failures <= 22 and st.brain_requests == st.brain_failures
        else:
            # The brain answered, unusably: the next request keeps to the 0.2 Hz rate (no storm).
            assert 3 <= st.brain_failures <= 5 and st.brain_requests <= st.brain_failures + 1
    finally:
        cb.stop()
        brain.stop()


def test_no_brain_runs_on_fallback(sim):
    cb = start_cerebellum(sim, None, "--lockstep")
    try:
        gt = run_episode(sim, cb, "stage1", 4, sim_seconds=20.0)
        assert not gt.collisions and gt.path_length > 1.0
        assert value(metrics_text(cb), "cerebra_cerebellum_brain_requests_total") == 0
    finally:
        cb.stop()


def test_chunked_brain_is_played_out_and_refilled(sim):
    brain = start_brain("chunk")
    cb = start_cerebellum(sim, brain, "--lockstep")
    try:
        gt = run_episode(sim, cb, "stage1", 5, sim_seconds=10.0)
        assert not gt.collisions
        st = settled_status(cb)
        # 1 s chunks refilled at half: far more often than the 0.2 Hz rate would allow.
        assert st.brain_requests >= 10
        assert value(metrics_text(cb), "cerebra_cerebellum_decisions_total", source="brain") > 50
    finally:
        cb.stop()
        brain.stop()


def test_request_carries_frame_instruction_and_scan_summary(sim):
    brain = start_brain("forward")
    cb = start_cerebellum(sim, brain, "--lockstep")
    try:
        run_episode(sim, cb, "stage2", 0, sim_seconds=1.0, text="find the white cylinder")
        body = brain_stats(brain)["last_body"]
        assert body["instruction"] == "find the white cylinder"
        assert body["image_len"] > 1000 and body["timestamp"] > 1.7e9
        ctx = body["sensor_context"]
        assert ctx["source"] == "laser_scan"
        scan = ctx["scan"]
        assert scan["ok"] is True and 0 < scan["global_min_m"] <= scan["global_med_m"]
        for key in ("angle_min", "angle_max", "angle_increment", "range_min", "range_max", "ranges_valid_ratio",
                    "front_min_m", "left_min_m", "right_min_m", "obstacle_front", "scan_age_s"):
            assert key in scan
        assert ctx["odom"] == {"v": pytest.approx(0.0, abs=1e-3), "omega": pytest.approx(0.0, abs=1e-3)}  # at rest
        # Later requests carry the robot's velocities (a policy's state): it is moving by then.
        run_episode(sim, cb, "stage2", 0, sim_seconds=6.0, text="find the white cylinder")
        assert brain_stats(brain)["requests"] >= 3
        odom = brain_stats(brain)["last_body"]["sensor_context"]["odom"]
        assert 0.01 < abs(odom["v"]) <= 0.27 or 0.01 < abs(odom["omega"]) <= 1.9
    finally:
        cb.stop()
        brain.stop()


def test_grpc_service_instruction_status_and_sigterm_stop(sim):
    cb = start_cerebellum(sim, None, "--lockstep")
    c, s = cb_stub(cb), sim_stub(sim)
    try:
        with pytest.raises(grpc.RpcError) as err:
            c.SetInstruction(cerebellum_pb2.SetInstructionRequest(text="   "))
        assert err.value.code() == grpc.StatusCode.INVALID_ARGUMENT
        s.Reset(sim_pb2.ResetRequest(scenario="stage1", seed=6))
        watch = c.WatchStatus(cerebellum_pb2.WatchStatusRequest(min_interval_s=0))
        ack = c.SetInstruction(cerebellum_pb2.SetInstructionRequest(text="explore", id="abc"))
        assert (ack.id, ack.text) == ("abc", "explore") and ack.accepted_at > 0
        seen = []
        for st in watch:
            seen.append(st)
            if st.source == cerebellum_pb2.FALLBACK and st.last_twist.linear_x > 0.1:
                break
            assert len(seen) < 200
        watch.cancel()
        st = c.GetStatus(cerebellum_pb2.GetStatusRequest())
        assert st.instruction == "explore" and st.instruction_id == "abc" and st.lockstep and st.sim_connected
        assert st.loop.ticks > 0 and st.lidar.global_min_m > 0 and st.episode_id
        assert st.robot_kind == "mobile_base" and not st.last_action and not st.interventions
        wait_until(lambda: s.GetGroundTruth(sim_pb2.GetGroundTruthRequest()).speed > 0.1, 10, what="driving")
        # Stop clears the instruction: stop twists until the odometry says at rest, then the lockstep sim idles.
        c.Stop(cerebellum_pb2.StopRequest())
        wait_until(lambda: c.GetStatus(cerebellum_pb2.GetStatusRequest()).source == cerebellum_pb2.STOP, 5,
                   what="stop")
        wait_until(lambda: s.GetGroundTruth(sim_pb2.GetGroundTruthRequest()).at_rest, 5, what="at rest")
        t_idle = s.GetGroundTruth(sim_pb2.GetGroundTruthRequest())
        time.sleep(0.3)
        assert s.GetGroundTruth(sim_pb2.GetGroundTruthRequest()).sim_time == t_idle.sim_time
        # SIGTERM while driving: a stop twist goes out before exit.
        c.SetInstruction(cerebellum_pb2.SetInstructionRequest(text="explore"))
        wait_until(lambda: s.GetGroundTruth(sim_pb2.GetGroundTruthRequest()).speed > 0.1, 10, what="driving")
        cb.proc.send_signal(signal.SIGTERM)
        assert cb.proc.wait(15) == 0
        gt = s.GetGroundTruth(sim_pb2.GetGroundTruthRequest())
        assert gt.speed < 0.05, gt
    finally:
        cb.stop()
