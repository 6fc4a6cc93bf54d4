"""Drive a real `cerebra-sim` (lockstep) with the rule brain, for calibration and closed-loop tests.

The brain is reached over real HTTP; the loop stands in for the cerebellum's essentials
(SPEC section 2: scan summary, hard avoid at 0.40 m, clamp to the robot limits, ramp)
without importing its code. Frames and ground truth come over gRPC (protos/cerebra/v1/sim.proto).
"""

from __future__ import annotations

import base64
import math
import os
import re
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field

import grpc

from cerebra.common.grpc_util import wait_for_serving
from cerebra.v1 import sim_pb2, sim_pb2_grpc

SIM = os.path.join(os.path.dirname(sys.executable), "cerebra-sim")


class Sim:
    """A lockstep cerebra-sim process on an ephemeral port plus a keep-latest observation stream."""

    def __init__(self) -> None:
        self.errlog = tempfile.NamedTemporaryFile("w+", suffix=".log", delete=False)
        env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
        self.proc = subprocess.Popen([SIM, "--clock", "lockstep", "--host", "127.0.0.1", "--grpc-port", "0",
                                      "--metrics-port", "0"], stdout=subprocess.DEVNULL, stderr=self.errlog, env=env)
        port = None
        deadline = time.monotonic() + 60
        while port is None and time.monotonic() < deadline and self.proc.poll() is None:
            with open(self.errlog.name) as f:
                m = re.search(r"gRPC listening on [\d.]+:(\d+)", f.read())
            port = int(m.group(1)) if m else None
            time.sleep(0.1)
        if port is None:
            self.close()
            raise RuntimeError("cerebra-sim did not start: " + open(self.errlog.name).read()[-2000:])
        self.target = f"127.0.0.1:{port}"
        wait_for_serving(self.target, timeout_s=60)
        self.channel = grpc.insecure_channel(self.target)
        self.stub = sim_pb2_grpc.SimStub(self.channel)
        self._latest: sim_pb2.Observation | None = None
        self._cond = threading.Condition()
        self._stream = self.stub.StreamObservations(sim_pb2.StreamObservationsRequest())
        threading.Thread(target=self._pump, daemon=True).start()

    def _pump(self) -> None:
        try:
            for obs in self._stream:
                with self._cond:
                    self._latest = obs
                    self._cond.notify_all()
        except grpc.RpcError:
            pass

    def wait_obs(self, seq_after: int, timeout_s: float = 10.0) -> sim_pb2.Observation:
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while self._latest is None or self._latest.seq <= seq_after:
                left = deadline - time.monotonic()
                if left <= 0:
                    raise TimeoutError("no observation from the sim")
                self._cond.wait(left)
            return self._latest

    def reset(self, scenario: str, seed: int) -> tuple[sim_pb2.Arena, sim_pb2.Observation]:
        before = self._latest.seq if self._latest is not None else -1
        resp = self.stub.Reset(sim_pb2.ResetRequest(scenario=scenario, seed=seed))
        obs = self.wait_obs(before)
        while obs.episode_id != resp.episode_id:
            obs = self.wait_obs(obs.seq)
        return resp.arena, obs

    def step(self, lin: float, ang: float, after_seq: int) -> sim_pb2.Observation:
        ack = self.stub.SendTwist(sim_pb2.Twist(linear_x=lin, angular_z=ang))
        obs = self.wait_obs(after_seq)
        while obs.seq < ack.seq:
            obs = self.wait_obs(obs.seq)
        return obs

    def truth(self) -> sim_pb2.GroundTruth:
        return self.stub.GetGroundTruth(sim_pb2.GetGroundTruthRequest())

    def close(self) -> None:
        try:
            self._stream.cancel()
            self.channel.close()
        except AttributeError:
            pass
        self.proc.terminate()
        try:
            self.proc.wait(10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
        self.errlog.close()
        os.unlink(self.errlog.name)


def _sector_min(ranges: list[float], centre_deg: int, half_deg: int) -> float:
    vals = [ranges[(centre_deg + k) % 360] for k in range(-half_deg, half_deg + 1)]
    finite = [v for v in vals if math.isfinite(v)]
    return min(finite) if finite else math.inf


def scan_summary(scan: sim_pb2.LaserScan) -> dict:
    """The cerebellum's scan summary (SPEC section 3, CONTRACTS.md sectors)."""
    r = list(scan.ranges)
    finite = sorted(v for v in r if math.isfinite(v))
    if not finite:
        return {"ok": False, "reason": "no finite range"}
    front, left, right = _sector_min(r, 0, 15), _sector_min(r, 90, 20), _sector_min(r, 270, 20)

    def num(v: float) -> float | None:
        return v if math.isfinite(v) else None

    return {"ok": True, "angle_min": scan.angle_min, "angle_max": scan.angle_max,
            "angle_increment": scan.angle_increment, "range_min": scan.range_min, "range_max": scan.range_max,
            "ranges_valid_ratio": len(finite) / len(r), "global_min_m": finite[0],
            "global_med_m": finite[len(finite) // 2], "front_min_m": num(front), "left_min_m": num(left),
            "right_min_m": num(right), "obstacle_front": front < 0.40, "scan_age_s": 0.0}


@dataclass
class Episode:
    scenario: str
    seed: int
    reached: bool = False
    collisions: int = 0
    sim_time: float = 0.0
    final_distance: float = math.nan
    sources: dict[str, int] = field(default_factory=dict)


def run_episode(sim: Sim, act, scenario: str, seed: int, brain_period_s: float = 5.0,
                time_limit_s: float | None = None, instruction: str = "go to the white cylinder",
                freshness_s: float = 6.0, chunk_threshold: float = 0.5) -> Episode:
    """Closed loop on sim time, like the cerebellum (SPEC section 2): a brain request every
    `brain_period_s` (or when half of a chunk is left), chunk actions played one per 0.1 s tick,
    held actions kept until `freshness_s`, hard avoid at 0.40 m, clamp, ramp.

    `act(instruction, jpeg, sensor_context) -> (actions, action_dt_s)` asks the brain.
    """
    arena, obs = sim.reset(scenario, seed)
    limit = time_limit_s or arena.time_limit_s or 60.0
    ep = Episode(scenario, seed)
    cur_lin = cur_ang = 0.0
    held: tuple[tuple[float, float], float] | None = None  # (action, expires)
    queue: list[tuple[tuple[float, float], float]] = []  # chunk actions with their expiry
    chunk_len = 0
    next_brain = 0.0
    dt = arena.control_period_s or 0.1
    while obs.sim_time < limit:
        now = obs.sim_time
        summary = scan_summary(obs.scan)
        queue = [q for q in queue if q[1] > now]
        refill = chunk_len > 0 and len(queue) <= chunk_threshold * chunk_len
        if now >= next_brain - 1e-9 or refill:
            actions, adt = act(instruction, obs.frame.jpeg, {"source": "laser_scan", "scan": summary})
            next_brain = now + brain_period_s
            if adt:
                held, chunk_len = None, len(actions)
                queue = [(a, min(now + (i + 2) * adt, now + freshness_s)) for i, a in enumerate(actions)]
            else:
                queue, chunk_len = [], 0
                held = (actions[0], now + freshness_s)
        if held and held[1] <= now:
            held = None
        brain = queue.pop(0)[0] if queue else (held[0] if held else None)
        front = summary.get("front_min_m") or math.inf
        if front < 0.40:
            left, right = summary.get("left_min_m") or math.inf, summary.get("right_min_m") or math.inf
            want, source = (0.0, 0.9 if left >= right else -0.9), "hard_avoid"
        elif brain is not None:
            want, source = brain, "brain"
        else:
            want, source = (0.15, 0.0), "fallback"
        ep.sources[source] = ep.sources.get(source, 0) + 1
        lin = max(-0.26, min(0.26, want[0]))
        ang = max(-1.82, min(1.82, want[1]))
        cur_lin += max(-0.5 * dt, min(0.5 * dt, lin - cur_lin))
        cur_ang += max(-2.0 * dt, min(2.0 * dt, ang - cur_ang))
        obs = sim.step(cur_lin, cur_ang, obs.seq)
        gt = sim.truth()
        ep.collisions = len(gt.collisions)
        ep.sim_time, ep.final_distance = gt.sim_time, gt.distance_to_target
        if gt.collisions:
            break
        if gt.reached:
            ep.reached = True
            break
    return ep


def http_act(client) -> callable:
    def act(instruction: str, jpeg: bytes, ctx: dict) -> tuple[float, float]:
        r = client.post("/act", json={"instruction": instruction, "image_b64": base64.b64encode(jpeg).decode(),
                                      "sensor_context": ctx})
        r.raise_for_status()
        body = r.json()
        actions = [(a["linear_x"], a["angular_z"]) for a in body.get("actions") or [body["action"]]]
        return actions, body.get("action_dt_s")
    return act
