"""The arm engine: a robosuite task served like the mobile sim (same Sim service, same fan-out).

Every robosuite call runs on one worker thread (it owns the EGL context). Lockstep: one SendAction =
one control step (50 ms) then one observation; Reset publishes the first observation. Realtime: a
pacer steps at 20 Hz on the wall clock with the latest action; no action for `action_timeout_s` ->
the zero action (delta OSC holds the pose, the gripper keeps its state).
"""

from __future__ import annotations

import logging
import threading
import time
import uuid
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any, TypeVar

import numpy as np

from cerebra.common.arm import ARM
from cerebra.sim import metrics
from cerebra.sim.actions import WrongRobotError, clip_action
from cerebra.sim.arm import messages
from cerebra.sim.arm.env import ArmEnv, StepOut
from cerebra.sim.broadcast import Broadcaster
from cerebra.sim.frames import KINDS
from cerebra.v1 import sim_pb2

log = logging.getLogger("cerebra.sim.arm")
_MAX_BEHIND_S = 0.25  # further behind the wall clock than this and the pacer drops time instead of racing
T = TypeVar("T")


@dataclass
class ArmConfig:
    clock: str = "lockstep"
    width: int = 128
    height: int = 128
    jpeg_quality: int = 80
    action_timeout_s: float = 0.5


class ArmEngine:
    kind = ARM.kind
    scenario_names = ARM.scenarios

    def __init__(self, cfg: ArmConfig, scenario: str = "lift", seed: int = 0) -> None:
        self.cfg = cfg
        self.broadcaster = Broadcaster(cameras=ARM.camera_names)
        metrics.zero_labelled_counters(ARM.scenarios)
        metrics.zero_frame_counters(ARM.camera_names, KINDS)
        self._pool = ThreadPoolExecutor(1, thread_name_prefix="sim-arm")
        self._envs: dict[str, ArmEnv] = {}
        self._lock = threading.Lock()  # guards the latest action and its time (realtime)
        self._action: np.ndarray = np.zeros(ARM.action_dim)
        self._last_action_mono = time.monotonic()
        self._fresh = False  # an action arrived that no step has applied yet
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._seq = 0
        self._sim_time = 0.0
        self.scenario, self.seed, self.episode_id = scenario, seed, ""
        self.reset(scenario, seed)

    def _run(self, fn: Any, *args: Any) -> Any:
        return self._pool.submit(fn, *args).result()

    # --- lifecycle ----------------------------------------------------------------------------
    def start(self) -> None:
        if self.cfg.clock == "realtime" and self._thread is None:
            self._thread = threading.Thread(target=self._realtime_loop, name="sim-arm-pacer", daemon=True)
            self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
        self.broadcaster.close()
        self._run(self._close_envs)
        self._pool.shutdown(wait=True)

    def _close_envs(self) -> None:
        for env in self._envs.values():
            env.close()
        self._envs.clear()

    # --- commands -----------------------------------------------------------------------------
    def reset(self, scenario: str, seed: int) -> sim_pb2.Arena:
        """New episode (soft reset; a scenario's first use builds its task). Publishes the first observation."""
        scenario = scenario or self.scenario
        if scenario not in ARM.scenarios:
            raise ValueError(f"unknown scenario {scenario!r}; expected one of {', '.join(ARM.scenarios)}")
        return self._run(self._reset, scenario, seed)

    def _reset(self, scenario: str, seed: int) -> sim_pb2.Arena:
        if scenario not in self._envs:
            t0 = time.monotonic()
            self._envs[scenario] = ArmEnv(scenario, self.cfg.width, self.cfg.height)
            log.info("built robosuite task %s in %.1fs", scenario, time.monotonic() - t0)
        self.broadcaster.plan(self._seq + 1, True)   # an episode's first observation: every camera, for everyone
        out = self._envs[scenario].reset(seed)
        with self._lock:  # a new episode starts from the zero action (nothing carried over)
            self._action = np.zeros(ARM.action_dim)
            self._last_action_mono = time.monotonic()
            self._fresh = False
        self.scenario, self.seed = scenario, seed
        self.episode_id = f"{scenario}-{seed}-{uuid.uuid4().hex[:8]}"
        metrics.RESETS.labels(scenario=scenario).inc()
        self._publish(out)
        log.info("episode %s", self.episode_id)
        return messages.arena(scenario, seed, self.episode_id, self._envs[scenario].scene)

    def send_twist(self, lin: float, ang: float) -> sim_pb2.TwistAck:
        raise WrongRobotError("this robot takes SendAction (a 7-D OSC_POSE action), not SendTwist")

    def send_action(self, values: list[float]) -> sim_pb2.ActionAck:
        """Check and clip (ActionError), then apply: lockstep steps once and publishes one observation."""
        applied, clipped = clip_action(values, ARM.action_low, ARM.action_high)
        if self.cfg.clock == "lockstep":
            seq = self._run(self._step, np.asarray(applied))
        else:
            with self._lock:
                self._action = np.asarray(applied)
                self._last_action_mono = time.monotonic()
                self._fresh = True
            seq = self._seq
        return sim_pb2.ActionAck(values=applied, clipped=clipped, sim_time=self._sim_time, seq=seq)

    def _step(self, action: np.ndarray) -> int:
        """One control step rendering only the cameras some subscriber needs at it."""
        plan = self.broadcaster.plan(self._seq + 1, False)
        render = frozenset(ARM.camera_names) if plan.rate else plan.render
        t0 = time.perf_counter()
        out = self._envs[self.scenario].step(action, render)
        metrics.STEP_SECONDS.observe(time.perf_counter() - t0)
        return self._publish(out)

    def _publish(self, out: StepOut) -> int:
        t0 = time.perf_counter()
        obs = messages.observation(out, self.episode_id, self.cfg.jpeg_quality)
        metrics.ENCODE_SECONDS.observe(time.perf_counter() - t0)
        for cam in out.images:
            metrics.FRAMES_RENDERED.labels(camera=cam).inc()
        self._seq += 1
        self._sim_time = out.sim_time
        obs.seq = self._seq
        self.broadcaster.publish(obs)
        metrics.OBSERVATIONS.inc()
        metrics.SIM_TIME.set(out.sim_time)
        return self._seq

    # --- realtime -----------------------------------------------------------------------------
    def _current_action(self) -> np.ndarray:
        """The latest action; the zero action once it is stale (but every action is applied at least once)."""
        with self._lock:
            idle = time.monotonic() - self._last_action_mono > self.cfg.action_timeout_s
            fresh, self._fresh = self._fresh, False
            if idle and not fresh and self._action.any():
                self._action = np.zeros(ARM.action_dim)
                metrics.WATCHDOG_STOPS.inc()
                log.info("watchdog: no action for %.2fs, holding the pose", self.cfg.action_timeout_s)
            return self._action.copy()

    def _realtime_loop(self) -> None:
        period = ARM.control_period_s
        due = time.monotonic()
        while not self._stop.is_set():
            self._run(self._step, self._current_action())
            due += period
            now = time.monotonic()
            if now - due > _MAX_BEHIND_S:  # overloaded: drop time rather than race to catch up
                metrics.FRAMES_DROPPED.inc()
                due = now
            self._stop.wait(max(0.0, due - now))

    # --- queries ------------------------------------------------------------------------------
    def robot_spec(self) -> sim_pb2.RobotSpec:
        return messages.robot_spec(self.cfg.width, self.cfg.height)

    def ground_truth(self) -> sim_pb2.GroundTruth:
        return self._run(self._ground_truth)

    def _ground_truth(self) -> sim_pb2.GroundTruth:
        return messages.ground_truth(self._envs[self.scenario], self.episode_id, self.seed)

    def arena(self) -> sim_pb2.Arena:
        return messages.arena(self.scenario, self.seed, self.episode_id, self._envs[self.scenario].scene)

    @property
    def latest_seq(self) -> int:
        return self._seq
