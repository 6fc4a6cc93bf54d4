"""The real `cerebra-sim` process over loopback gRPC: streaming, twists, resets, errors, health, SIGTERM."""

from __future__ import annotations

import math
import threading
import time
import urllib.request
from typing import Any

import grpc
import pytest
from grpc_health.v1 import health_pb2, health_pb2_grpc

from cerebra.v1 import sim_pb2


class Watcher:
    """Collects a stream of observations on a background thread."""

    def __init__(self, sim: Any, omit_image: bool = False) -> None:
        self.obs: list[sim_pb2.Observation] = []
        self.cond = threading.Condition()
        self.call = sim.stub().StreamObservations(sim_pb2.StreamObservationsRequest(omit_image=omit_image))
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        try:
            for o in self.call:
                with self.cond:
                    self.obs.append(o)
                    self.cond.notify_all()
        except grpc.RpcError:
            pass

    def wait_for(self, pred, timeout: float = 10.0) -> sim_pb2.Observation:
        deadline = time.monotonic() + timeout
        with self.cond:
            while True:
                for o in reversed(self.obs):
                    if pred(o):
                        return o
                left = deadline - time.monotonic()
                if left <= 0:
                    raise AssertionError(f"no matching observation in {timeout}s ({len(self.obs)} received)")
                self.cond.wait(left)

    def close(self) -> None:
        self.call.cancel()


def test_lockstep_stream_twist_reset(lockstep_sim: Any) -> None:
    stub = lockstep_sim.stub()
    reset = stub.Reset(sim_pb2.ResetRequest(scenario="stage1", seed=3))
    assert reset.episode_id and reset.arena.scenario == "stage1" and reset.arena.control_period_s == pytest.approx(0.1)
    w = Watcher(lockstep_sim)
    first = w.wait_for(lambda o: o.episode_id == reset.episode_id)
    assert first.sim_time == 0.0
    assert len(first.scan.ranges) == 360 and first.frame.jpeg[:2] == b"\xff\xd8"
    assert (first.frame.width, first.frame.height) == (320, 240)
    acks = [stub.SendTwist(sim_pb2.Twist(linear_x=0.2, angular_z=0.0)) for _ in range(10)]
    assert acks[-1].sim_time == pytest.approx(1.0)
    assert [a.seq for a in acks] == list(range(acks[0].seq, acks[0].seq + 10))
    last = w.wait_for(lambda o: o.seq == acks[-1].seq)
    assert last.odom.v == pytest.approx(0.2, rel=0.03)
    moved = math.hypot(last.odom.x - reset.arena.start.x, last.odom.y - reset.arena.start.y)
    assert 0.15 < moved < 0.21
    gt = stub.GetGroundTruth(sim_pb2.GetGroundTruthRequest())
    assert gt.episode_id == reset.episode_id and gt.path_length == pytest.approx(moved, abs=0.01)
    # A second reset starts a new episode with a new first observation at sim time 0.
    again = stub.Reset(sim_pb2.ResetRequest(scenario="", seed=4))
    assert again.arena.scenario == "stage1" and again.episode_id != reset.episode_id
    assert w.wait_for(lambda o: o.episode_id == again.episode_id).sim_time == 0.0
    w.close()


def test_clamp_and_bad_inputs(lockstep_sim: Any) -> None:
    stub = lockstep_sim.stub()
    ack = stub.SendTwist(sim_pb2.Twist(linear_x=5.0, angular_z=-9.0))
    assert ack.clamped and (ack.linear_x, ack.angular_z) == (pytest.approx(0.26), pytest.approx(-1.82))
    assert not stub.SendTwist(sim_pb2.Twist(linear_x=0.1, angular_z=0.1)).clamped
    for bad in (float("nan"), float("inf"), -float("inf")):
        with pytest.raises(grpc.RpcError) as err:
            stub.SendTwist(sim_pb2.Twist(linear_x=0.0, angular_z=bad))
        assert err.value.code() == grpc.StatusCode.INVALID_ARGUMENT and "finite" in err.value.details()
    with pytest.raises(grpc.RpcError) as err:
        stub.Reset(sim_pb2.ResetRequest(scenario="stage9"))
    assert err.value.code() == grpc.StatusCode.INVALID_ARGUMENT and "stage9" in err.value.details()
    # The server keeps serving after the errors.
    assert stub.GetArena(sim_pb2.GetArenaRequest()).scenario.startswith("stage")
    assert stub.SendTwist(sim_pb2.Twist()).sim_time > 0


def test_many_subscribers_and_omit_image(lockstep_sim: Any) -> None:
    stub = lockstep_sim.stub()
    watchers = [Watcher(lockstep_sim, omit_image=i % 2 == 1) for i in range(6)]
    ack = None
    for _ in range(3):
        ack = stub.SendTwist(sim_pb2.Twist(linear_x=0.0, angular_z=0.5))
    assert ack is not None
    for i, w in enumerate(watchers):
        o = w.wait_for(lambda o: o.seq == ack.seq)
        assert o.HasField("frame") == (i % 2 == 0)
        w.close()


def test_realtime_drives_and_watchdog_stops(realtime_sim: Any) -> None:
    stub = realtime_sim.stub()
    reset = stub.Reset(sim_pb2.ResetRequest(scenario="stage1", seed=1))
    w = Watcher(realtime_sim, omit_image=True)
    w.wait_for(lambda o: o.episode_id == reset.episode_id)
    t_end = time.monotonic() + 1.0
    while time.monotonic() < t_end:  # a 10 Hz driver, like the cerebellum
        stub.SendTwist(sim_pb2.Twist(linear_x=0.2, angular_z=0.0))
        time.sleep(0.1)
    moving = w.wait_for(lambda o: o.episode_id == reset.episode_id and o.odom.v > 0.15)
    # No more twists: the watchdog stops the wheels within 0.5 s (+ braking) of sim time.
    stopped = w.wait_for(lambda o: o.sim_time > moving.sim_time + 0.5 and abs(o.odom.v) < 0.01, timeout=5)
    assert stopped.sim_time - moving.sim_time < 1.5
    # Observations come every 0.1 s of sim time (an overloaded machine may drop some, never add any).
    times = [o.sim_time for o in w.obs if o.episode_id == reset.episode_id]
    gaps = sorted(b - a for a, b in zip(times, times[1:], strict=False))
    assert gaps[0] >= 0.098 and gaps[len(gaps) // 10] == pytest.approx(0.1, abs=0.01)
    w.close()


def test_metrics_endpoint(realtime_sim: Any) -> None:
    with urllib.request.urlopen(f"http://127.0.0.1:{realtime_sim.metrics_port}/metrics", timeout=5) as resp:
        text = resp.read().decode()
    for name in ("cerebra_sim_real_time_factor", "cerebra_sim_physics_step_seconds", "cerebra_sim_render_seconds",
                 "cerebra_sim_observation_subscribers", "cerebra_sim_collisions_total",
                 "cerebra_sim_observations_published_total"):
        assert name in text
    with urllib.request.urlopen(f"http://127.0.0.1:{realtime_sim.metrics_port}/readyz", timeout=5) as resp:
        assert resp.status == 200


def test_health_goes_serving_and_sigterm_exits_cleanly(sim_launcher: Any) -> None:
    sim = sim_launcher.start("--clock", "lockstep", "--scenario", "stage4", wait=False)
    try:
        channel = grpc.insecure_channel(sim.target)
        health = health_pb2_grpc.HealthStub(channel)
        first = health.Check(health_pb2.HealthCheckRequest(service="cerebra.v1.Sim"), timeout=5).status
        assert first == health_pb2.HealthCheckResponse.NOT_SERVING  # the scene is still loading
        deadline = time.monotonic() + 60
        while health.Check(health_pb2.HealthCheckRequest(), timeout=5).status != health_pb2.HealthCheckResponse.SERVING:
            assert time.monotonic() < deadline
            time.sleep(0.05)
        w = Watcher(sim)
        w.wait_for(lambda o: True)
        assert sim_launcher.stop(sim) == 0  # graceful: streams end, then the process exits (else killed at 15 s)
        w.thread.join(timeout=5)
        assert not w.thread.is_alive()
        assert any("stopped" in line for line in sim.lines)
    finally:
        if sim.proc.poll() is None:
            sim.proc.kill()


def test_slow_subscriber_never_slows_physics(realtime_sim: Any) -> None:
    stub = realtime_sim.stub()
    slow = stub.StreamObservations(sim_pb2.StreamObservationsRequest())
    first = next(slow)  # then not read for a while (its mailbox keeps only the latest)
    fast = Watcher(realtime_sim, omit_image=True)
    start = fast.wait_for(lambda o: True)
    # The fast client keeps getting fresh observations, in order, while the other one reads nothing.
    later = fast.wait_for(lambda o: o.seq >= start.seq + 20, timeout=60)
    seen = [o for o in fast.obs if start.seq <= o.seq <= later.seq]
    assert [o.seq for o in seen] == sorted({o.seq for o in seen})
    assert all(b.sim_time > a.sim_time for a, b in zip(seen, seen[1:], strict=False))  # physics moved on
    assert later.sim_time - start.sim_time >= 0.1 * (later.seq - start.seq) - 0.01  # 10 Hz grid, drops only
    # The stalled client still works when it reads again.
    assert next(slow).seq > first.seq
    slow.cancel()
    fast.close()


def test_lockstep_reset_replays_identically_over_grpc(lockstep_sim: Any) -> None:
    stub = lockstep_sim.stub()

    def episode() -> list[tuple[float, ...]]:
        stub.Reset(sim_pb2.ResetRequest(scenario="stage3", seed=9))
        out = []
        for i in range(30):
            stub.SendTwist(sim_pb2.Twist(linear_x=0.2, angular_z=1.0 if i % 10 < 5 else -1.0))
            gt = stub.GetGroundTruth(sim_pb2.GetGroundTruthRequest())
            out.append((gt.robot.x, gt.robot.y, gt.robot.yaw, gt.path_length, *(o.x for o in gt.obstacles)))
        return out

    assert episode() == episode()
