"""Hardening: stale answers, chunk limits, brain outcomes and resets, watcher cap, loop death,
"no lidar reading", metrics from the first scrape, quiet connection resets."""

from __future__ import annotations

import concurrent.futures
import math
import socket
import struct
import sys
import time
import urllib.request
from typing import Any

import grpc
import numpy as np
import pytest
from cerebellum_helpers import box, cast
from cerebellum_procs import (
    HERE,
    brain_stats,
    cb_stub,
    metrics_text,
    run_episode,
    settled_status,
    sim_stub,
    start_brain,
    start_cerebellum,
)
from grpc_health.v1 import health_pb2, health_pb2_grpc

from cerebra.cerebellum.actions import BrainSchedule, Cmd
from cerebra.cerebellum.brain import BadResponseError, BrainRequest, BrainResult, ChunkLimits, parse_act_response
from cerebra.cerebellum.coordinator import BrainCoordinator
from cerebra.cerebellum.metrics import Metrics
from cerebra.cerebellum.navbrain import NavRequests
from cerebra.cerebellum.scan import digest_scan, lidar_reading
from cerebra.cerebellum.server import main as cerebellum_main
from cerebra.cerebellum.settings import CerebellumSettings
from cerebra.cerebellum.simlink import ObsRecord
from cerebra.common.net import free_port
from cerebra.common.polling import wait_until
from cerebra.common.sources import SOURCE_NAMES
from cerebra.testsupport.cli import expect_exit_2, expect_exit_2_in_process
from cerebra.testsupport.metrics import has, value
from cerebra.v1 import cerebellum_pb2, cerebellum_pb2_grpc, sim_pb2


def cfg(**kw: Any) -> CerebellumSettings:
    """Settings from defaults and `kw` only (no environment, no command line)."""
    return CerebellumSettings.model_validate(kw)


# ---- a: answers age from their frame's capture time -------------------------------------------------

class StandInBrain:
    """BrainClient's interface: `submit` returns a future that resolves to the BrainResult (here when
    the test answers), `reset` posts /reset."""

    def __init__(self) -> None:
        self.requests: list[BrainRequest] = []
        self.futures: list[concurrent.futures.Future[BrainResult]] = []
        self.resets = 0

    def start(self) -> None:
        pass

    def close(self) -> None:
        pass

    def reset(self) -> None:
        self.resets += 1

    def submit(self, req: BrainRequest) -> concurrent.futures.Future[BrainResult]:
        fut: concurrent.futures.Future[BrainResult] = concurrent.futures.Future()
        self.requests.append(req)
        self.futures.append(fut)
        return fut

    def answer(self, chunk: list[Cmd] | None = None, dt: float | None = None) -> None:
        req = self.requests[-1]
        self.futures[-1].set_result(BrainResult(req.tag, req.started_at, 0.5, True, Cmd(0.2, 0.0), chunk or [], dt,
                                                "stand-in", captured_at=req.captured_at))


def observation(t: float, frame_lag: float = 0.1) -> ObsRecord:
    """An observation arriving at t (realtime loop clock) whose frame is `frame_lag` older."""
    scan = digest_scan(cast(box(-2, -2, 2, 2)), 0.0, math.radians(1), 0.12, 3.5, t)
    return ObsRecord(1, "ep", t, t, scan, b"\xff\xd8 a jpeg", t - frame_lag)


def coordinator(**kw: object) -> tuple[BrainCoordinator, StandInBrain]:
    brain = StandInBrain()
    settings = cfg(brain_url="http://127.0.0.1:9", brain_hz=0.2, action_freshness_s=3.0, brain_timeout_s=2.0,
                   max_image_age_s=1.0, **kw)
    coord = BrainCoordinator(settings, Metrics(), lambda rec: rec.recv_mono, NavRequests(settings), parse_act_response,
                             client=brain)
    coord.set_instruction("go")
    return coord, brain


def no_wait(_fut: object) -> None:
    pass


def test_an_answer_expires_freshness_after_its_frame_was_captured_not_after_it_arrived():
    coord, brain = coordinator()
    coord.step(10.0, observation(10.0), no_wait)          # request from the frame captured at 9.9
    assert brain.requests[0].captured_at == pytest.approx(9.9)
    brain.answer()                                        # ... answered 2.5 s later
    step = coord.step(12.5, observation(12.5), no_wait)
    assert step.taken is not None and step.taken[0] == Cmd(0.2, 0.0)
    assert step.taken[1] == pytest.approx(2.6)            # its age counts from the frame
    assert coord.step(12.85, observation(12.85), no_wait).taken is not None
    assert coord.step(12.95, observation(12.95), no_wait).taken is None   # 9.9 + 3 s: gone
    assert coord.stats.outcomes == {"ok": 1}


def test_chunk_actions_whose_time_passed_while_the_brain_thought_are_skipped():
    coord, brain = coordinator()
    coord.step(10.0, observation(10.0), no_wait)
    brain.answer([Cmd(0.01 * i, 0.0) for i in range(10)], 0.1)
    step = coord.step(10.45, observation(10.45), no_wait)  # 0.55 s after the frame
    assert step.taken is not None and step.taken[0].lin == pytest.approx(0.04)   # slots 0-3 have passed
    assert step.queued == 5


def test_an_answer_that_arrives_too_late_for_any_of_its_actions_is_stale():
    coord, brain = coordinator()
    coord.step(10.0, observation(10.0), no_wait)
    brain.answer([Cmd(0.1, 0.0)] * 3, 0.1)                 # covers 0.4 s after its frame
    step = coord.step(10.6, observation(10.6), no_wait)
    assert step.taken is None
    assert coord.stats.outcomes == {"stale": 1} and coord.stats.failures == 1
    assert coord.stats.error.startswith("stale")
    # Stale keeps to the request rate: no new request before 5 s after the last one.
    coord.step(11.0, observation(11.0), no_wait)
    assert len(brain.requests) == 1


def test_settings_refuse_a_timeout_and_image_age_beyond_the_action_freshness():
    """What a user sees: exit 2 and the message, from the process."""
    expect_exit_2("cerebra-cerebellum", ["--brain-timeout-s", "25", "--max-image-age-s", "8"],
                  must_say=["brain_timeout_s", "max_image_age_s", "action_freshness_s"])


def test_settings_refuse_an_action_freshness_below_the_timeout_and_image_age():
    """The same validator's other case, through the script's main() in this process."""
    expect_exit_2_in_process(cerebellum_main, ["--action-freshness-s", "0", "--brain-hz", "1"],
                             must_say=["brain_timeout_s", "max_image_age_s"])


# ---- b: chunk limits --------------------------------------------------------------------------------

@pytest.mark.parametrize("body", [
    {"action": {"linear_x": 0, "angular_z": 0}, "actions": [{"linear_x": 0, "angular_z": 0}] * 101},
    {"action": {"linear_x": 0, "angular_z": 0}, "actions": [{"linear_x": 0, "angular_z": 0}] * 5,
     "action_dt_s": 0.005},
])
def test_chunks_beyond_the_limits_are_bad_answers(body):
    with pytest.raises(BadResponseError):
        parse_act_response(body, ChunkLimits(max_len=100, min_dt_s=0.01))
    parse_act_response({**body, "actions": body["actions"][:100], "action_dt_s": 0.01}, ChunkLimits(100, 0.01))


def test_an_unusable_answer_keeps_the_request_rate_even_for_a_chunk_refill():
    s = BrainSchedule(period_s=5.0, backoff_s=0.0)
    s.started(0.0)
    s.finished(0.1, ok=False, keep_rate=True)
    assert not s.due(4.9, refill=True) and s.due(5.0)
    s.started(5.0)
    s.finished(5.1, ok=False)                              # a transport failure: the backoff alone
    assert s.due(5.1)


@pytest.fixture(scope="module")
def lockstep_sim(shared_lockstep_sim):
    return shared_lockstep_sim   # the package's one lockstep sim (conftest)


@pytest.mark.parametrize("mode", ["longchunk", "densechunk"])
def test_oversized_or_too_dense_chunks_are_refused_at_the_request_rate(lockstep_sim, mode):
    brain = start_brain(mode)
    cb = start_cerebellum(lockstep_sim, brain, "--lockstep")
    try:
        gt = run_episode(lockstep_sim, cb, "stage1", 5, sim_seconds=10.0)
        assert not gt.collisions
        st = settled_status(cb)
        assert dict(st.brain_outcomes) == {"bad_answer": st.brain_failures}
        # 0.2 Hz over 10 s (plus one on the previous episode's last frame): no re-request storm.
        assert 2 <= st.brain_failures <= 4
        m = metrics_text(cb)
        assert value(m, "cerebra_cerebellum_decisions_total", source="brain") == 0
        assert value(m, "cerebra_cerebellum_brain_requests_total", outcome="bad_answer") == st.brain_failures
    finally:
        cb.stop()
        brain.stop()


# ---- f, g: brain resets and outcome counts ------------------------------------------------------------

def test_episode_change_and_new_instruction_reset_the_brain_before_the_next_request(lockstep_sim):
    brain = start_brain("forward")
    cb = start_cerebellum(lockstep_sim, brain, "--lockstep", "--brain-hz", "1")
    try:
        run_episode(lockstep_sim, cb, "stage1", 1, sim_seconds=2.0)
        first = brain_stats(brain)
        assert first["resets"] >= 2                      # the new episode and the new instruction
        assert first["events"][0] == "reset"
        run_episode(lockstep_sim, cb, "stage1", 2, sim_seconds=2.0)
        st = brain_stats(brain)
        assert st["resets"] >= first["resets"] + 2
        events = st["events"]
        i = len(first["events"])
        assert "reset" in events[i:i + 3] and events[i + 2:].count("act") >= 1   # reset before the new acts
        assert value(metrics_text(cb), "cerebra_cerebellum_brain_resets_total") == st["resets"]
        status = settled_status(cb)
        assert dict(status.brain_outcomes) == {"ok": status.brain_requests}
    finally:
        cb.stop()
        brain.stop()


def test_http_errors_are_counted_by_code(lockstep_sim):
    brain = start_brain("error", status=503)
    cb = start_cerebellum(lockstep_sim, brain, "--lockstep")
    try:
        run_episode(lockstep_sim, cb, "stage1", 3, sim_seconds=3.0)
        st = settled_status(cb)
        assert st.brain_failures >= 2 and dict(st.brain_outcomes) == {"http_503": st.brain_failures}
        assert value(metrics_text(cb), "cerebra_cerebellum_brain_requests_total",
                     outcome="http_503") == st.brain_failures
    finally:
        cb.stop()
        brain.stop()


@pytest.fixture(scope="module")
def realtime_sim(shared_realtime_sim):
    return shared_realtime_sim   # the package's one realtime sim (conftest)


def test_unreachable_brain_and_late_chunks_are_counted(realtime_sim):
    sim_stub(realtime_sim).Reset(sim_pb2.ResetRequest(scenario="stage1", seed=1))
    cb = start_cerebellum(realtime_sim, None, "--brain-backoff-s", "0.2", brain_url=f"http://127.0.0.1:{free_port()}")
    brain = start_brain("chunk", delay=1.5)   # 10 actions 0.1 s apart: all past due 1.5 s after the frame
    late = start_cerebellum(realtime_sim, brain, "--brain-hz", "1", "--brain-timeout-s", "2",
                            "--action-freshness-s", "3")
    try:
        for c in (cb, late):
            cb_stub(c).SetInstruction(cerebellum_pb2.SetInstructionRequest(text="go"))
        st = wait_until(lambda: (s := cb_stub(cb).GetStatus(cerebellum_pb2.GetStatusRequest())).brain_failures >= 2
                        and s, 20, what="unreachable brain failures")
        assert dict(st.brain_outcomes) == {"unreachable": st.brain_failures}
        st = wait_until(lambda: (s := cb_stub(late).GetStatus(cerebellum_pb2.GetStatusRequest())).brain_failures >= 2
                        and s, 30, what="stale chunks")
        assert dict(st.brain_outcomes) == {"stale": st.brain_failures}
        assert st.last_brain_error.startswith("stale")
        assert value(metrics_text(late), "cerebra_cerebellum_decisions_total", source="brain") == 0
    finally:
        late.stop()
        cb.stop()
        brain.stop()


# ---- e: "no lidar reading" is an unset field -----------------------------------------------------------

def test_a_sector_without_a_hit_has_no_reading():
    r = np.full(360, np.inf)
    r[0:10] = 1.2                       # only the front sees something
    reading = lidar_reading(digest_scan(r, 0.0, math.radians(1), 0.12, 3.5, 0.0), 0.4)
    assert (reading.front_m, reading.left_m, reading.right_m, reading.global_m) == (1.2, None, None, 1.2)
    assert lidar_reading(None, 0.4).front_m is None


def test_status_lidar_fields_are_set_with_a_scan_and_unset_without(realtime_sim):
    cb = start_cerebellum(realtime_sim, None)
    try:
        st = wait_until(lambda: (s := cb_stub(cb).GetStatus(cerebellum_pb2.GetStatusRequest())).loop.ticks > 3
                        and s.sim_connected and s, 20, what="ticks on the sim's scans")
        assert st.lidar.HasField("global_min_m") and 0.12 <= st.lidar.global_min_m <= 3.5
    finally:
        cb.stop()


@pytest.fixture(scope="module")
def lone():
    """A cerebellum with no sim and no brain (its ticks run on the monotonic fallback)."""
    p = start_cerebellum(None, None, "--max-watchers", "16", "--robot", "mobile_base")
    yield p
    p.stop()


def test_without_a_scan_no_lidar_field_is_set(lone):
    st = wait_until(lambda: (s := cb_stub(lone).GetStatus(cerebellum_pb2.GetStatusRequest())).loop.ticks > 2 and s,
                    10, what="ticks")
    for name in ("front_min_m", "left_min_m", "right_min_m", "global_min_m"):
        assert not st.lidar.HasField(name), name
    assert not st.lidar.obstacle_front


# ---- h: every labelled counter exported from the first scrape ------------------------------------------

def test_a_fresh_process_exports_every_known_label_set_at_zero(lone):
    m = metrics_text(lone)
    expected = [("decisions_total", "source", s) for s in SOURCE_NAMES]
    expected += [("safety_interventions_total", "kind", k) for k in ("hard_avoid", "slowdown", "blocked", "escape",
                                                                    "stop", "yield", "evade")]
    expected += [("brain_requests_total", "outcome", o) for o in ("ok", "timeout", "unreachable", "bad_answer",
                                                                 "stale", "http_502", "http_503", "http_504")]
    expected += [("brain_failures_total", "reason", o) for o in ("timeout", "unreachable", "bad_answer", "stale",
                                                                "http_500")]
    expected += [("brain_requests_skipped_total", "reason", r) for r in ("no_frame", "stale_frame")]
    for name, label, want in expected:
        assert has(m, f"cerebra_cerebellum_{name}", **{label: want}), (name, want)


# ---- c: status watchers never starve the control RPCs ----------------------------------------------------

def test_watchers_beyond_the_cap_are_refused_and_stop_still_answers(lone):
    channel = grpc.insecure_channel(lone.target)
    stub = cerebellum_pb2_grpc.CerebellumStub(channel)
    watches = [stub.WatchStatus(cerebellum_pb2.WatchStatusRequest()) for _ in range(16)]
    try:
        for w in watches:
            next(w)                       # each stream is open and holds its server thread
        extra = stub.WatchStatus(cerebellum_pb2.WatchStatusRequest(), timeout=10)
        with pytest.raises(grpc.RpcError) as err:
            next(extra)
        assert err.value.code() == grpc.StatusCode.RESOURCE_EXHAUSTED
        t0 = time.monotonic()
        ack = stub.Stop(cerebellum_pb2.StopRequest(), timeout=3)
        print(f"Stop with 16 watchers answered in {(time.monotonic() - t0) * 1000:.1f} ms")
        assert ack.id == ""
        assert stub.GetStatus(cerebellum_pb2.GetStatusRequest(), timeout=3).loop.ticks > 0
    finally:
        for w in watches:
            w.cancel()
        channel.close()
    # The slots of cancelled streams serve new watchers (once the server has noticed the cancel).
    stub = cb_stub(lone)
    first = wait_until(lambda: next(stub.WatchStatus(cerebellum_pb2.WatchStatusRequest(), timeout=10)), 10,
                       what="a watcher slot", swallow=True)
    assert first.loop.control_hz == 10


# ---- i: a probe that resets its connection logs nothing --------------------------------------------------

def reset_connection(port: int, send: bytes = b"") -> None:
    s = socket.create_connection(("127.0.0.1", port), timeout=5)
    s.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))   # close = RST
    if send:
        s.sendall(send)
    s.close()


def test_probes_that_reset_their_connection_leave_no_traceback(lone):
    before = len(lone.lines)
    for port in (lone.metrics_port, lone.port):
        reset_connection(port)
        reset_connection(port, b"GET /healthz HTTP/1.1\r\n")
    with urllib.request.urlopen(f"http://127.0.0.1:{lone.metrics_port}/healthz", timeout=5) as r:
        assert r.status == 200          # served after the resets, so they have been handled
    time.sleep(0.3)
    log = "".join(lone.lines[before:])
    assert "Traceback" not in log and "ConnectionResetError" not in log, log


# ---- d: the control loop dying takes the service down --------------------------------------------------

def test_a_dead_control_loop_goes_not_serving_and_exits_non_zero():
    cb = start_cerebellum(None, None, "--robot", "mobile_base",
                          argv0=[sys.executable, str(HERE / "cerebellum_crashing.py"), "30"])
    try:
        channel = grpc.insecure_channel(cb.target)
        watch = health_pb2_grpc.HealthStub(channel).Watch(health_pb2.HealthCheckRequest(service=""), timeout=30)
        states = []
        try:
            for resp in watch:
                states.append(resp.status)
                if resp.status == health_pb2.HealthCheckResponse.NOT_SERVING:
                    break
        except grpc.RpcError:
            pass
        assert states[:1] == [health_pb2.HealthCheckResponse.SERVING]
        assert health_pb2.HealthCheckResponse.NOT_SERVING in states
        code = cb.proc.wait(20)
        assert code != 0
        assert "stopped unexpectedly" in cb.log() and "injected controller bug" in cb.log()
    finally:
        cb.stop()
