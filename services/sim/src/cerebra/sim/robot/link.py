"""`RobotLink`: one LeRobot `Robot` behind the surface the Sim servicer drives (the engine's).

All robot calls are serialised by one lock (a motors bus or a simulator takes one command at a time).
A pacer thread reads `get_observation()` every control period on the wall clock and publishes it
through the sim's keep-latest fan-out; `SendAction` goes to `robot.send_action` at once. Realtime only:
a real robot has no lockstep. Time (`Observation.sim_time`) is wall seconds since the episode began.
"""

from __future__ import annotations

import logging
import threading
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

from cerebra.sim import metrics as sim_metrics
from cerebra.sim.actions import ActionError, WrongRobotError, clip_action
from cerebra.sim.broadcast import Broadcaster
from cerebra.sim.robot import metrics, spec
from cerebra.v1 import sim_pb2

log = logging.getLogger("cerebra.sim.robot")
_MAX_BEHIND_S = 0.25  # further behind the wall clock than this and the pacer drops ticks instead of racing
_LOG_EVERY = 100      # a failing get_observation is logged on its 1st, 101st, ... failure


class ActionDroppedError(RuntimeError):
    """An action not sent to the robot because a newer one went first or its caller gave up: ABORTED.
    A late command is worse than none (it would move the robot after what the caller did next)."""


class NoGroundTruthError(RuntimeError):
    """GetGroundTruth on a real robot (it has no privileged state): FAILED_PRECONDITION."""


@runtime_checkable
class SimulatedRobot(Protocol):
    """What a simulated robot offers beyond LeRobot's interface (CerebraSimArm has it; hardware does not)."""

    scenarios: tuple[str, ...]

    def reset_episode(self, scenario: str, seed: int) -> None: ...
    def table_contacts(self) -> list[str]: ...
    def ground_truth(self, episode_id: str) -> sim_pb2.GroundTruth: ...


@dataclass
class Episode:
    scenario: str
    seed: int
    episode_id: str
    started: float  # time.monotonic() at its start


def new_episode(robot_type: str, scenario: str, seed: int) -> Episode:
    return Episode(scenario, seed, f"{scenario or robot_type}-{seed}-{uuid.uuid4().hex[:8]}", time.monotonic())


def control_period(robot: Any, fps: float, default_fps: float) -> float:
    """`fps` if set, else the robot's own `control_period_s` (cerebra_sim_arm: 0.05 s), else 1/default_fps."""
    if fps > 0:
        return 1.0 / fps
    own = getattr(robot, "control_period_s", None)
    return float(own) if isinstance(own, int | float) and own > 0 else 1.0 / default_fps


class RobotLink:
    kind = spec.KIND

    def __init__(self, robot: Any, robot_type: str, period_s: float, jpeg_quality: int) -> None:
        self.robot, self.robot_type, self.period_s, self.jpeg_quality = robot, robot_type, period_s, jpeg_quality
        self.features = spec.map_features(robot.observation_features, robot.action_features)
        self.low, self.high = spec.action_bounds(robot, self.features.action_names)
        self.sim = isinstance(robot, SimulatedRobot)
        self.scenario_names: tuple[str, ...] = tuple(robot.scenarios) if self.sim else ()
        self.spec = spec.robot_spec(robot_type, self.features, self.low, self.high, period_s, self.scenario_names)
        self.broadcaster = Broadcaster(cameras=[c.name for c in self.spec.cameras])
        self._lock = threading.Lock()
        self._publish_lock = threading.Lock()
        self._arrival_lock = threading.Lock()
        self._arrivals = 0  # SendActions numbered as they arrive ...
        self._applied = 0   # ... and the number of the latest one sent to the robot
        self._seq = 0
        self._published = 0
        self._failures = 0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        first = getattr(robot, "scenario", "") if self.sim else ""
        self.episode = new_episode(robot_type, first, int(getattr(robot, "seed", 0)))
        if self.features.ignored:
            log.info("features not served: %s", ", ".join(self.features.ignored))

    # --- lifecycle ----------------------------------------------------------------------------
    def start(self) -> None:
        self.tick()  # the first observation is there before anyone subscribes
        self._thread = threading.Thread(target=self._loop, name="robot-bridge-pacer", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Stop the pacer, end the streams, disconnect the robot (a real arm: torque off, as LeRobot does)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
        self.broadcaster.close()
        with self._lock:
            if self.robot.is_connected:
                self.robot.disconnect()

    def _loop(self) -> None:
        due = time.monotonic()
        while not self._stop.is_set():
            due += self.period_s
            now = time.monotonic()
            if now - due > _MAX_BEHIND_S:  # a slow robot read: drop ticks rather than race to catch up
                sim_metrics.FRAMES_DROPPED.inc()
                due = now
            if self._stop.wait(max(0.0, due - now)):
                return
            self.tick()

    def tick(self) -> None:
        """Read the robot once and publish the observation (a failed read is logged and skipped)."""
        try:
            with self._lock, metrics.READ_SECONDS.time():
                obs = self.robot.get_observation()
                contacts = self.robot.table_contacts() if self.sim else []
                episode = self.episode
                self._seq += 1
                stamp = spec.Stamp(round(time.monotonic() - episode.started, 6), episode.episode_id, self._seq)
        except Exception:
            metrics.READ_ERRORS.inc()
            self._failures += 1
            if self._failures % _LOG_EVERY == 1:
                log.exception("get_observation failed (%d so far)", self._failures)
            return
        with sim_metrics.ENCODE_SECONDS.time():
            msg = spec.observation(obs, self.features, stamp, self.jpeg_quality, contacts)  # outside the lock
        with self._publish_lock:  # never publish an older read after a newer one (a Reset's beside a tick's)
            if stamp.seq > self._published:
                self._published = stamp.seq
                self.broadcaster.publish(msg)
                sim_metrics.OBSERVATIONS.inc()

    # --- commands -----------------------------------------------------------------------------
    def send_twist(self, lin: float, ang: float) -> sim_pb2.TwistAck:
        raise WrongRobotError(f"this robot ({self.robot_type}) takes SendAction "
                              f"({len(self.features.action_names)}-D: {', '.join(self.features.action_names)}), "
                              "not SendTwist")

    def send_action(self, values: list[float], wanted: Callable[[], bool] = lambda: True) -> sim_pb2.ActionAck:
        """Check (ActionError: length, NaN/inf) and clip to the spec, then `robot.send_action`; the ack
        carries what the robot says it sent (it may clip further, e.g. SO-100's max_relative_target).
        Actions reach the robot in arrival order: one that waited for the robot while a newer one went
        first, or whose caller no longer `wanted` it (its deadline passed), is dropped (ActionDroppedError)."""
        try:
            applied, clipped = clip_action(values, self.low, self.high)
        except ActionError:
            metrics.ACTIONS.labels(result="invalid").inc()
            raise
        names = self.features.action_names
        with self._arrival_lock:
            self._arrivals += 1
            mine = self._arrivals
        with self._lock, metrics.ACTION_SECONDS.time():
            if mine < self._applied or not wanted():
                metrics.ACTIONS.labels(result="dropped").inc()
                raise ActionDroppedError("dropped: a newer action was sent first" if mine < self._applied
                                         else "dropped: its caller gave up while the robot was busy")
            self._applied = mine
            sent = self.robot.send_action(dict(zip(names, applied, strict=True)))
            elapsed = time.monotonic() - self.episode.started
            seq = self._seq
        out = [float(sent.get(n, a)) for n, a in zip(names, applied, strict=True)]
        clipped = clipped or out != applied
        metrics.ACTIONS.labels(result="clipped" if clipped else "ok").inc()
        return sim_pb2.ActionAck(values=out, clipped=clipped, sim_time=elapsed, seq=seq)

    def reset(self, scenario: str, seed: int) -> sim_pb2.Arena:
        """A simulated robot starts a new episode; a real one only a new episode id and clock (the
        robot is not moved: putting the scene back is the person's job). Publishes one observation."""
        with self._lock:
            if self.sim:
                self.robot.reset_episode(scenario, seed)
                scenario = self.robot.scenario
            self.episode = new_episode(self.robot_type, scenario, seed)
        sim_metrics.RESETS.labels(scenario=scenario or self.robot_type).inc()
        log.info("episode %s", self.episode.episode_id)
        self.tick()
        return self.arena()

    # --- queries ------------------------------------------------------------------------------
    def robot_spec(self) -> sim_pb2.RobotSpec:
        return self.spec

    def ground_truth(self) -> sim_pb2.GroundTruth:
        if not self.sim:
            raise NoGroundTruthError(f"{self.robot_type} is a real robot: no privileged ground truth")
        with self._lock:
            return self.robot.ground_truth(self.episode.episode_id)

    def arena(self) -> sim_pb2.Arena:
        ep = self.episode
        limits = getattr(self.robot, "time_limit_s", {}) if self.sim else {}
        scene = getattr(self.robot, "arm_scene", None) if self.sim else None
        return sim_pb2.Arena(scenario=ep.scenario, seed=ep.seed, episode_id=ep.episode_id,
                             time_limit_s=float(limits.get(ep.scenario, 0.0)), control_period_s=self.period_s,
                             arm_scene=scene() if scene is not None else None)

    @property
    def latest_seq(self) -> int:
        return self._seq
