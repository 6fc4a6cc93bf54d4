"""Realtime clock against the real sim: single flight with a slow brain, a hanging brain, stream loss."""

from __future__ import annotations

import time

import pytest
from cerebellum_procs import brain_stats, cb_stub, sim_stub, start_brain, start_cerebellum, start_sim

from cerebra.common.net import free_port
from cerebra.common.polling import wait_until
from cerebra.v1 import cerebellum_pb2, sim_pb2


def status(cb):
    return cb_stub(cb).GetStatus(cerebellum_pb2.GetStatusRequest())


@pytest.fixture(scope="module")
def rt_sim(shared_realtime_sim):
    return shared_realtime_sim   # the package's one realtime sim (conftest)


def test_single_flight_with_a_10s_brain(rt_sim):
    brain = start_brain("forward", delay=10.0)
    # brain_hz 5: a request would be due every 0.2 s if single flight did not hold.
    cb = start_cerebellum(rt_sim, brain, "--brain-hz", "5", "--brain-backoff-s", "0", "--brain-timeout-s", "15",
                          "--action-freshness-s", "20")
    try:
        sim_stub(rt_sim).Reset(sim_pb2.ResetRequest(scenario="stage1", seed=1))
        cb_stub(cb).SetInstruction(cerebellum_pb2.SetInstructionRequest(text="go"))
        wait_until(lambda: brain_stats(brain)["requests"] >= 1, 5, what="first request")
        t0 = time.monotonic()
        # While the first request hangs for 10 s nothing else goes out and no brain action is used
        # (the robot is on fallback, or stopped while a loaded machine delays observations).
        while time.monotonic() - t0 < 6.0:
            st = brain_stats(brain)
            assert st["max_in_flight"] == 1 and st["requests"] == 1
            assert status(cb).source != cerebellum_pb2.BRAIN
            time.sleep(0.5)
        wait_until(lambda: status(cb).brain_latency_ms > 9000, 8, what="the slow answer")
        st = brain_stats(brain)
        assert st["max_in_flight"] == 1 and st["requests"] <= 2
    finally:
        cb.stop()
        brain.stop()


def test_hanging_brain_times_out_and_robot_stays_on_fallback(rt_sim):
    brain = start_brain("hang")
    cb = start_cerebellum(rt_sim, brain, "--brain-timeout-s", "1.0")
    try:
        sim_stub(rt_sim).Reset(sim_pb2.ResetRequest(scenario="stage1", seed=2))
        cb_stub(cb).SetInstruction(cerebellum_pb2.SetInstructionRequest(text="go"))
        st = wait_until(lambda: (s := status(cb)).brain_failures >= 2 and s, 30, what="timeouts")
        assert "no answer within 1s" in st.last_brain_error
        assert st.source != cerebellum_pb2.BRAIN
        assert brain_stats(brain)["max_in_flight"] >= 1
        # The tick never waits on the hung request: it keeps ticking.
        wait_until(lambda: status(cb).loop.ticks >= st.loop.ticks + 10, 5, what="ticks while the brain hangs")
        gt = sim_stub(rt_sim).GetGroundTruth(sim_pb2.GetGroundTruthRequest())
        assert not gt.collisions
    finally:
        cb.stop()
        brain.stop()


def test_stream_drop_stops_the_robot_and_the_loop_recovers():
    port = free_port()
    sim = start_sim("--clock", "realtime", port=port)
    cb = start_cerebellum(sim, None, "--obs-timeout-s", "0.5")
    try:
        cb_stub(cb).SetInstruction(cerebellum_pb2.SetInstructionRequest(text="explore"))
        wait_until(lambda: status(cb).last_twist.linear_x > 0.1, 10, what="driving on fallback")
        sim.stop(sig_kill=True)
        st = wait_until(lambda: (s := status(cb)).source == cerebellum_pb2.STOP and s, 3, what="stop on stream loss")
        assert st.last_twist.linear_x == 0 and st.last_twist.angular_z == 0
        assert not status(cb).sim_connected
        sim = start_sim("--clock", "realtime", port=port)
        wait_until(lambda: status(cb).sim_connected, 15, what="reconnect")
        wait_until(lambda: status(cb).last_twist.linear_x > 0.1, 10, what="driving again")
        wait_until(lambda: sim_stub(sim).GetGroundTruth(sim_pb2.GetGroundTruthRequest()).path_length > 0.05, 10,
                   what="the robot moving in the new sim")
    finally:
        cb.stop()
        sim.stop()
