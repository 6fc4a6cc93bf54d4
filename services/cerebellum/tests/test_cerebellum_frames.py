"""Frames on demand in the cerebellum, without processes (issue 26): when a brain request may fall due,
when the loop asks the sim for a frame, and that a due request waits for it instead of backing off."""

from __future__ import annotations

import concurrent.futures

import pytest

from cerebra.cerebellum.actions import ActionCache, BrainSchedule, Cmd
from cerebra.cerebellum.armbrain import ArmRequests, vector_parser
from cerebra.cerebellum.armlink import ArmRecord
from cerebra.cerebellum.brain import OK, BrainRequest, BrainResult, parse_act_response
from cerebra.cerebellum.coordinator import BrainCoordinator
from cerebra.cerebellum.frames import FrameDemand, frame_wait, lead_s
from cerebra.cerebellum.metrics import Metrics
from cerebra.cerebellum.navbrain import NavRequests
from cerebra.cerebellum.robotspec import RobotSpec
from cerebra.cerebellum.scan import ScanView
from cerebra.cerebellum.settings import CerebellumSettings
from cerebra.cerebellum.simlink import MobileLink, ObsRecord
from cerebra.common.arm import ARM
from cerebra.v1 import sim_pb2

METRICS = Metrics()


# ---- the schedule and the cache, looked at ahead of time -------------------------------------------
def test_due_by_looks_ahead_without_changing_the_schedule() -> None:
    s = BrainSchedule(0.5, 1.0)
    s.started(10.0)
    s.finished(10.0, True)
    assert not s.due_by(10.4) and s.due_by(10.5)
    assert not s.due(10.4)   # nothing moved
    s.started(10.5)
    assert s.due_by(11.0) and not s.due(11.0)   # in flight now, but answered by then it is due


def test_refill_due_counts_the_chunk_left_at_a_later_time() -> None:
    cache: ActionCache[Cmd] = ActionCache(6.0, 0.1)
    assert not cache.refill_due(0.0, 0.5)   # no chunk playing
    cache.put_chunk([Cmd(0.1, 0.0)] * 10, 0.1, 0.0)
    assert not cache.refill_due(0.0, 0.5)
    assert not cache.refill_due(0.55, 0.5)  # action i expires at 0.1 * (i + 2): 6 left then
    assert cache.refill_due(0.65, 0.5)      # 5 left
    assert cache.refill_due(0.55, 0.5, takes=1)   # 6 left less one taken before then
    assert cache.queued() == 10             # and nothing was dropped


# ---- when to ask --------------------------------------------------------------------------------
def test_the_lead_is_one_step_in_lockstep_and_two_ticks_realtime_within_the_frame_age() -> None:
    assert lead_s(True, 0.1, 1.0) == 0.1
    assert lead_s(False, 0.05, 1.0) == 0.1
    assert lead_s(False, 0.5, 0.4) == 0.2
    assert frame_wait(False, 0.1) == 0.0 and frame_wait(True, 0.1) > 0


def test_frame_demand_asks_once_per_request_and_again_only_when_the_frame_did_not_come() -> None:
    d = FrameDemand(retry_obs=3)
    assert not d.should_ask(1, due=False, waiting=False, frame_seq=-1)
    assert d.should_ask(2, due=True, waiting=False, frame_seq=-1)
    assert not d.should_ask(3, due=True, waiting=False, frame_seq=-1)    # asked, still coming
    assert not d.should_ask(3, due=True, waiting=False, frame_seq=3)     # it came
    assert not d.should_ask(4, due=False, waiting=False, frame_seq=3)    # the request went out: reset
    assert d.should_ask(8, due=True, waiting=False, frame_seq=3)
    assert d.should_ask(11, due=True, waiting=False, frame_seq=3)        # lost: asked again after 3
    assert d.should_ask(12, due=True, waiting=True, frame_seq=12)        # came but unusable: again at once


# ---- the coordinator ----------------------------------------------------------------------------
class Brain:
    """A brain that answers every request at once with one forward action."""

    def __init__(self) -> None:
        self.bodies: list[dict[str, object]] = []

    def start(self) -> None: ...
    def close(self) -> None: ...
    def reset(self) -> None: ...

    def submit(self, req: BrainRequest) -> concurrent.futures.Future[BrainResult[Cmd]]:
        self.bodies.append(req.body)
        fut: concurrent.futures.Future[BrainResult[Cmd]] = concurrent.futures.Future()
        fut.set_result(BrainResult(req.tag, req.captured_at, 0.01, True, action=Cmd(0.1, 0.0), reason=OK))
        return fut


def rec(seq: int, t: float, jpeg: bytes = b"", stamp: float = 0.0) -> ObsRecord:
    return ObsRecord(seq, "ep", t, t, ScanView.__new__(ScanView), jpeg, stamp)


def coordinator(frame_wait_s: float) -> tuple[BrainCoordinator[ObsRecord, Cmd], Brain]:
    cfg = CerebellumSettings(brain_hz=2.0, send_sensor_context=False)
    brain = Brain()
    c: BrainCoordinator[ObsRecord, Cmd] = BrainCoordinator(cfg, METRICS, lambda r: r.sim_time, NavRequests(cfg), parse_act_response, client=brain,
                                                           frame_wait_s=frame_wait_s)
    c.set_instruction("go")
    return c, brain


def test_frame_due_follows_the_brain_rate_and_the_instruction() -> None:
    c, brain = coordinator(0.4)
    assert c.frame_due(0.0)                      # a new instruction: due at once
    c.step(0.0, rec(1, 0.0, b"\xff\xd8a", 0.0), lambda f: None)
    assert len(brain.bodies) == 1
    assert not c.frame_due(0.4) and c.frame_due(0.5)
    c.set_instruction("")
    assert not c.frame_due(9.0)


def test_a_due_request_waits_for_its_frame_then_goes_out_with_it() -> None:
    c, brain = coordinator(0.4)
    c.step(0.0, rec(1, 0.0), lambda f: None)     # due, but this observation has no frame
    assert brain.bodies == [] and c.waiting_for_frame
    c.step(0.1, rec(2, 0.1, b"\xff\xd8a", 0.1), lambda f: None)
    assert len(brain.bodies) == 1 and not c.waiting_for_frame


def test_without_waiting_a_frameless_request_is_skipped_and_backs_off_as_before() -> None:
    c, brain = coordinator(0.0)
    c.step(0.0, rec(1, 0.0), lambda f: None)
    assert not c.waiting_for_frame
    c.step(0.1, rec(2, 0.1, b"\xff\xd8a", 0.1), lambda f: None)
    assert brain.bodies == []                    # the 1 s backoff
    c2, _ = coordinator(0.4)
    for i in range(5):                           # a frame never comes: after the wait, as before
        c2.step(i * 0.1, rec(i, i * 0.1), lambda f: None)
    assert not c2.waiting_for_frame


# ---- the link carries the episode's latest frame forward -----------------------------------------
def test_an_observation_without_a_frame_carries_the_episodes_latest() -> None:
    link = MobileLink("127.0.0.1:1", lambda r: None, lambda up: None, on_demand=True)
    try:
        def obs(seq: int, episode: str, jpeg: bytes = b"") -> ObsRecord:
            o = sim_pb2.Observation(seq=seq, episode_id=episode, sim_time=seq * 0.1)
            if jpeg:
                o.frame.CopyFrom(sim_pb2.CameraFrame(jpeg=jpeg, stamp=seq * 0.1, name="front"))
            return link._record(o, 0.0)

        assert obs(1, "a", b"one").jpeg == b"one" and link.frame_seq == 1
        later = obs(2, "a")
        assert later.jpeg == b"one" and later.frame_stamp == 0.1 and link.frame_seq == 1
        assert obs(3, "b").jpeg == b""            # never across episodes
        req = link.subscription()
        assert req.frames.mode == sim_pb2.FRAMES_ON_REQUEST and req.subscriber_id == link.subscriber_id
        every = MobileLink("127.0.0.1:1", lambda r: None, lambda up: None)
        assert every.subscription().frames.mode == sim_pb2.FRAMES_ALL
        every._channel.close()
    finally:
        link._channel.close()   # never started: no stream thread to stop


# ---- a sim (or a proxy) without RequestFrames ------------------------------------------------------
# gRPC's own connectivity poller (channel_ready_future) raises in its thread once the channel is closed.
@pytest.mark.filterwarnings("ignore::pytest.PytestUnhandledThreadExceptionWarning")
def test_without_request_frames_the_link_subscribes_again_for_every_frame() -> None:
    """A proxy that forwards the subscription but not RequestFrames (UNIMPLEMENTED) would starve the
    brain of frames: the link falls back to FRAMES_ALL."""
    import threading
    import time
    from concurrent import futures

    import grpc

    from cerebra.v1 import sim_pb2_grpc

    modes: list[int] = []

    class OldSim(sim_pb2_grpc.SimServicer):
        def StreamObservations(self, request, context):  # noqa: N802
            modes.append(request.frames.mode)
            seq = 0
            while context.is_active():
                seq += 1
                obs = sim_pb2.Observation(seq=seq, episode_id="e", sim_time=seq * 0.1)
                if request.frames.mode == sim_pb2.FRAMES_ALL:
                    obs.frame.CopyFrom(sim_pb2.CameraFrame(jpeg=b"\xff\xd8x", stamp=obs.sim_time, name="front"))
                yield obs
                time.sleep(0.02)

    server = grpc.server(futures.ThreadPoolExecutor(4))
    sim_pb2_grpc.add_SimServicer_to_server(OldSim(), server)
    port = server.add_insecure_port("127.0.0.1:0")
    server.start()
    got: list[ObsRecord] = []
    seen = threading.Event()

    def on_obs(r: ObsRecord) -> None:
        got.append(r)
        if r.jpeg:
            seen.set()

    link = MobileLink(f"127.0.0.1:{port}", on_obs, lambda up: None, on_demand=True).start()
    try:
        deadline = time.monotonic() + 10
        while not link.connected and time.monotonic() < deadline:
            time.sleep(0.01)
        link.request_frames(wait=True)
        assert seen.wait(10), "no frame after the fallback"
        assert modes[0] == sim_pb2.FRAMES_ON_REQUEST and modes[-1] == sim_pb2.FRAMES_ALL
        assert not link.on_demand
    finally:
        link.close()
        server.stop(0)


# ---- a brain due every tick (brain_hz = the control rate) ------------------------------------------
class ChunkBrain:
    """Answers every request at once with a chunk of `n` actions `dt` apart (n = 1: the arm's expert
    stand-in, whose action expires two ticks after the frame it was computed from; n = 0: one action
    held until the freshness limit)."""

    def __init__(self, n: int, dt: float) -> None:
        self.n, self.dt = n, dt
        self.frames: list[float] = []   # the capture time of each request's frame
        self.bodies: list[dict[str, object]] = []

    def start(self) -> None: ...
    def close(self) -> None: ...
    def reset(self) -> None: ...

    def submit(self, req: BrainRequest) -> concurrent.futures.Future[BrainResult[Cmd]]:
        self.frames.append(req.captured_at)
        fut: concurrent.futures.Future[BrainResult[Cmd]] = concurrent.futures.Future()
        a = Cmd(0.1, 0.0)
        fut.set_result(BrainResult(req.tag, req.captured_at, 0.0, True, action=a, chunk=[a] * self.n,
                                   action_dt_s=self.dt, reason=OK, captured_at=req.captured_at))
        return fut


def lockstep_run(brain_hz: float, ticks: int, n: int, dt: float = 0.05) -> tuple[int, int, ChunkBrain, dict[str, int]]:
    """The loop's order of a lockstep tick on sim time, with a sim that renders a frame into the next
    observation only when asked (the first observation, the Reset's, carries one): the brain's step
    (a due request is awaited), then the frame ask (LoopBase.ask_frames), then the command steps the
    sim. (ticks that took a brain action, frames rendered, the brain, its outcomes)."""
    cfg = CerebellumSettings(brain_hz=brain_hz, send_sensor_context=False)
    brain = ChunkBrain(n, dt)
    c: BrainCoordinator[ObsRecord, Cmd] = BrainCoordinator(cfg, METRICS, lambda r: r.sim_time, NavRequests(cfg), parse_act_response, client=brain,
                                                           tick_s=dt, frame_wait_s=frame_wait(True, dt))
    c.set_instruction("go")
    demand, lead = FrameDemand(), lead_s(True, dt, cfg.max_image_age_s)
    frame, frame_seq, asked, acted, rendered = (b"\xff\xd8a", 0.0), 0, False, 0, 1
    for seq in range(ticks):
        now = seq * dt
        if asked:
            frame, frame_seq, asked, rendered = (b"\xff\xd8a", now), seq, False, rendered + 1
        step = c.step(now, rec(seq, now, *frame), lambda f: None)
        acted += step.taken is not None
        due = c.frame_due(now + lead)
        asked = demand.should_ask(seq, due, c.waiting_for_frame, frame_seq, c.answered)
    return acted, rendered, brain, c.stats.outcomes


def test_a_brain_due_every_tick_gets_a_fresh_frame_every_tick_in_lockstep() -> None:
    """brain_hz = the control rate: each request needs the next step's frame. Asking once per stretch of
    due ticks sent frames ever older, their one-tick actions came back stale and the arm held (watchdog)."""
    acted, rendered, brain, outcomes = lockstep_run(20.0, 40, n=1)
    assert outcomes == {OK: 40} and acted == 40
    assert brain.frames == [pytest.approx(i * 0.05) for i in range(40)]   # each request: its own step's frame
    assert rendered == 40                        # one per request: the Reset's, then one step ahead of each


def test_a_slow_brain_still_gets_a_frame_only_for_its_requests() -> None:
    acted, rendered, brain, outcomes = lockstep_run(2.0, 100, n=0)   # 5 s at 20 Hz: a request every 10 ticks
    assert outcomes == {OK: 10} and acted == 100
    assert brain.frames == [pytest.approx(i * 0.5) for i in range(10)]
    assert rendered == 10                        # the Reset's, then one step ahead of each later request


# ---- a brain that never looks at the pixels (the adversarial one) ----------------------------------
def arm_coordinator(brain: object) -> tuple[BrainCoordinator[ArmRecord, tuple[float, ...]], CerebellumSettings]:
    spec = RobotSpec(ARM.kind, "panda", ARM.action_names, ARM.action_low, ARM.action_high, 0.05,
                     ARM.state_names, ARM.camera_names)
    cfg = CerebellumSettings(brain_hz=2.0, send_sensor_context=False)
    c: BrainCoordinator[ArmRecord, tuple[float, ...]] = BrainCoordinator(
        cfg, METRICS, lambda r: r.sim_time, ArmRequests(spec), vector_parser(spec.action_dim),
        client=brain, tick_s=0.05, frame_wait_s=frame_wait(True, 0.05))  # type: ignore[arg-type]
    c.set_instruction("lift")
    return c, cfg


def test_a_brain_that_ignores_images_gets_none_rendered_and_the_same_requests() -> None:
    """The arm in lockstep with a brain whose answers say images_used: false: after its first answer no
    frame is asked for; each request still goes out on its tick, with the latest frames the loop has
    and the fresh state, its capture time the observation's (so freshness and rows are as before)."""
    class BlindBrain(ChunkBrain):
        def submit(self, req: BrainRequest) -> concurrent.futures.Future[BrainResult[Cmd]]:
            fut = super().submit(req)
            fut.result().images_used = False
            self.bodies.append(req.body)
            return fut

    brain = BlindBrain(0, 0.05)
    c, cfg = arm_coordinator(brain)
    demand, lead = FrameDemand(), lead_s(True, 0.05, cfg.max_image_age_s)
    first = {name: b"\xff\xd8" + name.encode() for name in ARM.camera_names}   # the Reset's frames
    asks = 0
    for seq in range(100):   # 5 s at 20 Hz: a request every 10 ticks
        now = seq * 0.05
        r = ArmRecord(seq, "ep", now, now, first, 0.0, tuple(0.1 for _ in ARM.state_names), ARM.state_names)
        c.step(now, r, lambda f: None)
        asks += demand.should_ask(seq, c.frame_due(now + lead), c.waiting_for_frame, 0, c.answered)
    assert c.stats.outcomes == {OK: 10} and c.images_ignored
    assert brain.frames == [pytest.approx(i * 0.5) for i in range(10)]   # on time, each as old as its state
    assert asks == 0   # the Reset's frames were there for the first request; none asked after it
    assert all(set(b["images"]) == set(ARM.camera_names) for b in brain.bodies)


def test_a_failed_request_makes_the_loop_ask_for_frames_again() -> None:
    """A brain that said it ignores images and then fails may come back another one (that looks)."""
    class Answers(ChunkBrain):
        def __init__(self) -> None:
            super().__init__(0, 0.05)
            self.fail = False

        def submit(self, req: BrainRequest) -> concurrent.futures.Future[BrainResult[Cmd]]:
            fut = super().submit(req)
            res = fut.result()
            res.images_used = False
            if self.fail:
                res.ok, res.reason = False, "unreachable"
            return fut

    brain = Answers()
    c, _ = arm_coordinator(brain)
    frames = {name: b"\xff\xd8" for name in ARM.camera_names}
    state = tuple(0.1 for _ in ARM.state_names)
    c.step(0.0, ArmRecord(0, "ep", 0.0, 0.0, frames, 0.0, state, ARM.state_names), lambda f: None)
    assert c.images_ignored and not c.frame_due(0.5)
    brain.fail = True
    c.step(0.5, ArmRecord(10, "ep", 0.5, 0.5, frames, 0.0, state, ARM.state_names), lambda f: None)
    assert c.stats.outcomes == {OK: 1, "unreachable": 1}
    assert not c.images_ignored and c.frame_due(1.5)   # asked again once the backoff is over
