"""Frames on demand over real gRPC (loopback) against a real `cerebra-sim` (issue 26): a subscriber that
asks for no images gets none and the sim renders nothing for it; a subscriber that asks for every frame
still gets one in every observation; RequestFrames brings one frame in the next observation."""

from __future__ import annotations

import threading
import urllib.request
from collections.abc import Iterator
from typing import Any

import grpc
import pytest

from cerebra.v1 import sim_pb2, sim_pb2_grpc


def scrape(sim: Any, series: str) -> float:
    with urllib.request.urlopen(f"http://127.0.0.1:{sim.metrics_port}/metrics", timeout=5) as resp:
        text = resp.read().decode()
    line = next(line for line in text.splitlines() if line.startswith(series + " "))
    return float(line.rsplit(" ", 1)[1])


RENDERED = 'cerebra_sim_frames_rendered_total{camera="front"}'


class Watch:
    """A StreamObservations call read on its own thread into a list."""

    def __init__(self, stub: sim_pb2_grpc.SimStub, req: sim_pb2.StreamObservationsRequest) -> None:
        self.call = stub.StreamObservations(req)
        self.got: list[sim_pb2.Observation] = []
        self.cond = threading.Condition()
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        try:
            for obs in self.call:
                with self.cond:
                    self.got.append(obs)
                    self.cond.notify_all()
        except grpc.RpcError:
            pass

    def wait_seq(self, seq: int, timeout: float = 10.0) -> sim_pb2.Observation:
        with self.cond:
            assert self.cond.wait_for(lambda: any(o.seq >= seq for o in self.got), timeout), \
                f"no observation {seq} (got {[o.seq for o in self.got]})"
            return next(o for o in self.got if o.seq >= seq)

    def close(self) -> None:
        self.call.cancel()


@pytest.fixture
def sim(lockstep_sim: Any) -> Iterator[Any]:
    stub = lockstep_sim.stub()
    stub.Reset(sim_pb2.ResetRequest(scenario="stage1", seed=1), timeout=10)
    yield lockstep_sim


def step(stub: sim_pb2_grpc.SimStub) -> int:
    return int(stub.SendTwist(sim_pb2.Twist(linear_x=0.1), timeout=10).seq)


def test_no_image_subscribers_get_none_and_nothing_is_rendered(sim: Any) -> None:
    stub = sim.stub()
    none = Watch(stub, sim_pb2.StreamObservationsRequest(
        frames=sim_pb2.FrameSubscription(mode=sim_pb2.FRAMES_NONE), subscriber_kind="eval"))
    asker = Watch(stub, sim_pb2.StreamObservationsRequest(
        frames=sim_pb2.FrameSubscription(mode=sim_pb2.FRAMES_ON_REQUEST), subscriber_id="cb-1",
        subscriber_kind="cerebellum"))
    try:
        first = none.wait_seq(0)
        asker.wait_seq(first.seq)
        before = scrape(sim, RENDERED)
        seqs = [step(stub) for _ in range(10)]
        none.wait_seq(seqs[-1])
        asker.wait_seq(seqs[-1])
        assert scrape(sim, RENDERED) == before
        assert [o.seq for o in none.got if o.seq > first.seq] == seqs   # every observation, in order
        assert not any(o.HasField("frame") or o.frames for o in none.got + asker.got if o.seq > first.seq)
        assert all(len(o.scan.ranges) == 360 and o.HasField("odom") for o in none.got)

        ack = stub.RequestFrames(sim_pb2.RequestFramesRequest(subscriber_id="cb-1"), timeout=10)
        assert ack.seq == seqs[-1]
        asked = step(stub)
        got = asker.wait_seq(asked)
        assert got.seq == asked and got.frame.name == "front" and got.frame.jpeg[:2] == b"\xff\xd8"
        assert got.frame.stamp == got.sim_time                   # rendered at that very step
        assert scrape(sim, RENDERED) == before + 1
        assert scrape(sim, 'cerebra_sim_frames_sent_total{camera="front",subscriber="cerebellum"}') >= 1
        assert not none.wait_seq(asked).HasField("frame")
        nxt = step(stub)
        assert not asker.wait_seq(nxt).HasField("frame")        # one frame per request
        assert scrape(sim, RENDERED) == before + 1
    finally:
        none.close()
        asker.close()


def test_a_full_subscriber_still_gets_every_frame(sim: Any) -> None:
    stub = sim.stub()
    old = Watch(stub, sim_pb2.StreamObservationsRequest())    # an old client: no frames field at all
    none = Watch(stub, sim_pb2.StreamObservationsRequest(omit_image=True))
    try:
        first = old.wait_seq(0)
        before = scrape(sim, RENDERED)
        seqs = [step(stub) for _ in range(5)]
        old.wait_seq(seqs[-1])
        got = [o for o in old.got if o.seq > first.seq]
        assert [o.seq for o in got] == seqs
        assert all(o.frame.jpeg[:2] == b"\xff\xd8" and o.frame.stamp == o.sim_time for o in got)
        assert scrape(sim, RENDERED) == before + 5
        assert not any(o.HasField("frame") for o in none.got)
    finally:
        old.close()
        none.close()


def test_bad_frame_requests_are_refused_with_a_reason(sim: Any) -> None:
    stub = sim.stub()
    with pytest.raises(grpc.RpcError) as err:
        stub.RequestFrames(sim_pb2.RequestFramesRequest(subscriber_id="nobody"), timeout=10)
    assert err.value.code() == grpc.StatusCode.NOT_FOUND and "nobody" in (err.value.details() or "")
    call = stub.StreamObservations(sim_pb2.StreamObservationsRequest(
        frames=sim_pb2.FrameSubscription(mode=sim_pb2.FRAMES_ALL, cameras=["kitchen"])))
    with pytest.raises(grpc.RpcError) as err:
        next(iter(call))
    assert err.value.code() == grpc.StatusCode.INVALID_ARGUMENT and "kitchen" in (err.value.details() or "")
    assert step(stub) > 0   # the sim keeps serving


def test_the_arm_renders_only_the_cameras_asked_for(arm_sim: Any) -> None:
    stub = arm_sim.stub()
    stub.Reset(sim_pb2.ResetRequest(scenario="lift", seed=2), timeout=60)
    agent, hand = ('cerebra_sim_frames_rendered_total{camera="agentview"}',
                   'cerebra_sim_frames_rendered_total{camera="robot0_eye_in_hand"}')
    asker = Watch(stub, sim_pb2.StreamObservationsRequest(
        frames=sim_pb2.FrameSubscription(mode=sim_pb2.FRAMES_ON_REQUEST, cameras=["agentview"]),
        subscriber_id="cb-arm", subscriber_kind="cerebellum"))
    try:
        first = asker.wait_seq(0)
        assert sorted(f.name for f in first.frames) == ["agentview"]   # the reset's frames, its cameras only
        before = (scrape(arm_sim, agent), scrape(arm_sim, hand))

        def act() -> int:
            return int(stub.SendAction(sim_pb2.ActionVector(values=[0.0] * 7), timeout=30).seq)

        seqs = [act() for _ in range(4)]
        assert not any(o.frames for o in asker.got if o.seq in seqs)
        assert all(len(o.state.values) == 9 for o in asker.got)
        assert (scrape(arm_sim, agent), scrape(arm_sim, hand)) == before
        stub.RequestFrames(sim_pb2.RequestFramesRequest(subscriber_id="cb-arm"), timeout=10)
        got = asker.wait_seq(act())
        assert [f.name for f in got.frames] == ["agentview"] and got.frames[0].stamp == got.sim_time
        assert (scrape(arm_sim, agent), scrape(arm_sim, hand)) == (before[0] + 1, before[1])
        old = Watch(stub, sim_pb2.StreamObservationsRequest())
        try:
            old.wait_seq(got.seq)
            full = [old.wait_seq(act()) for _ in range(2)]
            assert all(sorted(f.name for f in o.frames) == ["agentview", "robot0_eye_in_hand"] for o in full)
            assert (scrape(arm_sim, agent), scrape(arm_sim, hand)) == (before[0] + 3, before[1] + 2)
        finally:
            old.close()
    finally:
        asker.close()
