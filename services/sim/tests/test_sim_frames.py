"""Frames on demand, without processes: each subscriber's need (frames.py), the fan-out (broadcast.py)
and the mobile engine rendering only what someone needs (issue 26)."""

from __future__ import annotations

import pytest

from cerebra.sim import frames, metrics
from cerebra.sim.broadcast import Broadcaster
from cerebra.sim.frames import DemandError, demand_of, plan, with_frames
from cerebra.v1 import sim_pb2

CAMS = ("agentview", "robot0_eye_in_hand")


def req(mode: int = frames.ALL, cameras: tuple[str, ...] = (), every_n: int = 0, ident: str = "",
        kind: str = "", omit_image: bool = False) -> sim_pb2.StreamObservationsRequest:
    return sim_pb2.StreamObservationsRequest(
        omit_image=omit_image, subscriber_id=ident, subscriber_kind=kind,
        frames=sim_pb2.FrameSubscription(mode=mode, cameras=list(cameras), every_n=every_n))


def obs(seq: int, names: tuple[str, ...] = CAMS) -> sim_pb2.Observation:
    return sim_pb2.Observation(seq=seq, frames=[sim_pb2.CameraFrame(name=n, jpeg=b"\xff\xd8" + n.encode())
                                                for n in names])


# ---- what each subscriber needs -------------------------------------------------------------------
def test_an_old_request_wants_every_frame_and_omit_image_none() -> None:
    every = demand_of(sim_pb2.StreamObservationsRequest(), CAMS)
    assert every.mode == frames.ALL and every.wanted(7, False) == frozenset(CAMS)
    none = demand_of(req(mode=frames.ON_REQUEST, ident="x", omit_image=True), CAMS)
    assert none.mode == frames.NONE and none.wanted(7, True) == frozenset()


def test_every_n_wants_the_multiples_of_n_and_an_episodes_first() -> None:
    d = demand_of(req(frames.EVERY_N, ("agentview",), every_n=3), CAMS)
    assert [bool(d.wanted(s, False)) for s in range(1, 8)] == [False, False, True, False, False, True, False]
    assert d.wanted(3, False) == frozenset({"agentview"})
    assert d.wanted(4, True) == frozenset({"agentview"})


def test_on_request_wants_only_what_was_asked_for_the_next_step() -> None:
    d = demand_of(req(frames.ON_REQUEST, ident="cb"), CAMS)
    assert d.wanted(1, False) == frozenset()
    frames.ask(d, ["robot0_eye_in_hand"], CAMS)
    p = plan([d], 2, False)
    assert p.render == frozenset({"robot0_eye_in_hand"}) and p.wanted == (frozenset({"robot0_eye_in_hand"}),)
    assert plan([d], 3, False).render == frozenset()   # one step only: the request was used up
    frames.ask(d, [], CAMS)                              # none named: the subscription's cameras
    assert plan([d], 4, False).render == frozenset(CAMS)


@pytest.mark.parametrize("bad, message", [
    (req(frames.EVERY_N, every_n=0), "every_n"),
    (req(frames.ON_REQUEST), "subscriber_id"),
    (req(frames.ALL, ("kitchen",)), "unknown camera 'kitchen'"),
    (req(7), "unknown frames mode"),
])
def test_a_subscription_the_sim_cannot_serve_is_refused_with_a_reason(bad: sim_pb2.StreamObservationsRequest,
                                                                     message: str) -> None:
    with pytest.raises(DemandError, match=message):
        demand_of(bad, CAMS)


def test_subscriber_kinds_are_a_bounded_label() -> None:
    assert frames.subscriber_kind("cerebellum") == "cerebellum"
    assert frames.subscriber_kind("") == "unspecified"
    assert frames.subscriber_kind("x" * 100) == frames.subscriber_kind("Robert'); DROP") == "other"


def test_the_plan_renders_nothing_for_image_less_and_rate_subscribers_only_ask_the_rate() -> None:
    none = demand_of(req(omit_image=True), CAMS)
    every = demand_of(req(), CAMS)
    assert plan([none], 5, False) == frames.Plan(frozenset(), False, (frozenset(),))
    p = plan([none, every], 5, False)
    assert p.render == frozenset() and p.rate   # FRAMES_ALL: at the camera's own rate
    assert plan([none], 1, True, CAMS).render == frozenset(CAMS)   # an episode's first: always


def test_with_frames_keeps_only_the_named_cameras_and_leaves_the_original() -> None:
    full = obs(4)
    one = with_frames(full, frozenset({"agentview"}))
    assert [f.name for f in one.frames] == ["agentview"] and one.seq == 4
    assert len(full.frames) == 2 and with_frames(full, frozenset(CAMS)) is full
    mobile = sim_pb2.Observation(frame=sim_pb2.CameraFrame(name="front", jpeg=b"j"))
    assert not with_frames(mobile, frozenset()).HasField("frame")


# ---- the fan-out ---------------------------------------------------------------------------------
def test_each_subscriber_gets_just_the_frames_it_needs() -> None:
    caster = Broadcaster(0, CAMS)
    every = caster.subscribe(caster.demand(req()))
    none = caster.subscribe(caster.demand(req(omit_image=True)))
    asker = caster.subscribe(caster.demand(req(frames.ON_REQUEST, ident="cb", kind="cerebellum")))
    p = caster.plan(1, False)
    assert p.render == frozenset() and p.rate
    caster.publish(obs(1))
    got = {name: sub.get(0.1) for name, sub in (("every", every), ("none", none), ("asker", asker))}
    assert {n: len(o.frames) for n, o in got.items() if o is not None} == {"every": 2, "none": 0, "asker": 0}
    assert got["none"] is not None and got["none"].seq == 1   # state still goes out every step
    assert caster.request_frames("cb", ["agentview"]) == 1
    assert caster.request_frames("nobody", []) == 0
    assert caster.plan(2, False).render == frozenset({"agentview"})
    caster.publish(obs(2))
    asked = asker.get(0.1)
    assert asked is not None and [f.name for f in asked.frames] == ["agentview"]


def test_a_late_subscriber_starts_with_the_latest_frames() -> None:
    caster = Broadcaster(0, CAMS)
    caster.plan(1, True)
    caster.publish(obs(1))
    caster.plan(2, False)
    caster.publish(obs(2, ()))   # nobody needed a frame at step 2
    late = caster.subscribe(caster.demand(req()))
    first = late.get(0.1)
    assert first is not None and first.seq == 2 and sorted(f.name for f in first.frames) == sorted(CAMS)
    bare = caster.subscribe(caster.demand(req(omit_image=True))).get(0.1)
    assert bare is not None and bare.seq == 2 and not bare.frames


def test_image_less_subscribers_of_a_backlog_broadcaster_get_every_observation() -> None:
    caster = Broadcaster(10, CAMS)
    rec = caster.subscribe(caster.demand(req(omit_image=True)))
    cb = caster.subscribe(caster.demand(req(frames.ON_REQUEST, ident="cb")))
    for seq in (1, 2, 3):
        caster.plan(seq, False)
        caster.publish(obs(seq, ()))
    assert [o.seq for o in iter(lambda: rec.get(0.01), None)] == [1, 2, 3]
    assert [o.seq for o in iter(lambda: cb.get(0.01), None)] == [3]   # keep-latest


# ---- the mobile engine renders only what someone needs -------------------------------------------
def _rendered() -> float:
    return metrics.FRAMES_RENDERED.labels(camera="front")._value.get()


def test_the_mobile_engine_renders_for_every_frame_subscribers_only() -> None:
    from cerebra.sim.engine import EngineConfig, MobileEngine

    engine = MobileEngine(EngineConfig(clock="lockstep", width=64, height=48), "stage1", 3)
    try:
        none = engine.broadcaster.subscribe(engine.broadcaster.demand(req(omit_image=True)))
        asker = engine.broadcaster.subscribe(engine.broadcaster.demand(req(frames.ON_REQUEST, ident="cb")))
        before = _rendered()
        for _ in range(5):
            engine.send_twist(0.1, 0.0)
        assert _rendered() == before
        got = [none.get(0.1) for _ in range(6)]   # the backlog: the reset's observation, then five steps
        assert [o.HasField("frame") for o in got if o is not None] == [False] * 6
        engine.broadcaster.request_frames("cb", [])
        engine.send_twist(0.1, 0.0)
        assert _rendered() == before + 1
        asked = asker.get(0.1)
        assert asked is not None and asked.frame.jpeg[:2] == b"\xff\xd8" and asked.frame.stamp == asked.sim_time
        every = engine.broadcaster.subscribe(False)
        for _ in range(3):
            engine.send_twist(0.1, 0.0)
        assert _rendered() == before + 4
        last = every.get(0.1)
        assert last is not None and last.frame.stamp == last.sim_time
    finally:
        engine.stop()


def test_a_request_made_while_a_step_renders_is_kept_for_the_next_step() -> None:
    caster = Broadcaster(0, CAMS)
    asker = caster.subscribe(caster.demand(req(frames.ON_REQUEST, ident="cb")))
    caster.plan(1, False)
    caster.request_frames("cb", [])   # arrives after the plan, while step 1 renders
    caster.publish(obs(1, ()))
    assert caster.plan(2, False).render == frozenset(CAMS)
    caster.publish(obs(2))
    got = [o for o in iter(lambda: asker.get(0.01), None)]
    assert [len(o.frames) for o in got] == [2]


def test_without_a_plan_each_request_brings_one_observation_with_frames() -> None:
    caster = Broadcaster(0, CAMS)   # the robot bridge: its frames come anyway, no plan
    asker = caster.subscribe(caster.demand(req(frames.ON_REQUEST, ident="cb")))
    caster.request_frames("cb", ["agentview"])
    sizes = []
    for seq in (1, 2):
        caster.publish(obs(seq))
        o = asker.get(0.1)
        sizes.append(len(o.frames) if o is not None else -1)
    assert sizes == [1, 0]
