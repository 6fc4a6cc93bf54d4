"""`cerebra record`'s two sources of episodes.

- expert: drives a lockstep sim directly with the privileged expert (expert.py) on ground truth;
- stack: a consumer of the shared episode driver (episode.py) that pairs every observation with
  the twist the cerebellum sent for it (from its status stream, matched on sim time), or, with
  `label="expert"`, with the expert's command for that observation's state (DAgger: the stack's
  brain drives, the expert says what it should have done).

Either way an episode ends reached / collision / time limit. Only successful ones are kept, except
expert-labelled ones: there a failure of the driving policy is what the data is for.
"""

from __future__ import annotations

import math
import queue
import time
from dataclasses import dataclass, field
from typing import Any

from cerebra.cli.episode import EpisodeSpec, EpisodeTimeoutError, drive_episode
from cerebra.cli.features import FrameFormat, frame, task_for
from cerebra.cli.stackclient import StackClient
from cerebra.v1 import cerebellum_pb2

ACTIVE_TASK_STATES = (cerebellum_pb2.TASK_ACCEPTED, cerebellum_pb2.TASK_RUNNING)

OBS_BUFFER = 400  # observations kept for matching statuses (oldest half dropped when full)


@dataclass
class Episode:
    seed: int
    task: str
    frames: list[dict[str, Any]] = field(default_factory=list)
    outcome: str = ""
    sim_time: float = 0.0
    path_length: float = 0.0


def ground_truth_outcome(gt: Any, limit_s: float) -> str:
    """"collision with X" / "success" (reached) / "time limit" / "" (still running)."""
    if gt.collisions:
        return f"collision with {getattr(gt.collisions[0], 'with')}"
    if gt.reached:
        return "success"
    if gt.sim_time >= limit_s:
        return "time limit"
    return ""


def run_expert_episode(sim: StackClient, scenario: str, seed: int, fmt: FrameFormat, tail_frames: int,
                       search_first: bool = False) -> Episode:
    """One expert episode in a lockstep sim: reached + collision-free (+ tail frames at rest) -> 'success'."""
    from cerebra.cli.expert import Expert, ExpertConfig

    ep = Episode(seed, task_for(seed))
    arena, obs = sim.reset_sim(scenario, seed)
    expert = Expert(arena, ExpertConfig(search_first=search_first))
    limit = float(arena.time_limit_s or 60.0)
    at_rest_frames = -1
    while True:
        gt = sim.ground_truth()
        if gt.collisions:
            ep.outcome = f"collision with {getattr(gt.collisions[0], 'with')}"
            break
        if gt.reached and at_rest_frames < 0:
            at_rest_frames = 0
        if at_rest_frames >= tail_frames:
            ep.outcome = "success"
            break
        if gt.sim_time >= limit:
            ep.outcome = "time limit"
            break
        obstacles = list(gt.obstacles) if expert.moving else None
        if at_rest_frames >= 0:
            cmd = (0.0, 0.0)
            at_rest_frames += 1
        else:
            cmd = expert.act(gt.robot.x, gt.robot.y, gt.robot.yaw, gt.distance_to_target, gt.sim_time, obstacles)
        ack, next_obs = sim.step(*cmd)
        ep.frames.append(frame(obs, (ack.linear_x, ack.angular_z), ep.task, fmt))
        obs = next_obs
        ep.sim_time, ep.path_length = gt.sim_time, gt.path_length
    return ep


class StackRecorder:
    """Records episodes of a running stack: observations (with images) paired with the cerebellum's twists."""

    def __init__(self, client: StackClient, label: str = "driven", search_first: bool = False) -> None:
        self.client = client
        self.label, self.search_first = label, search_first
        self.statuses: queue.Queue[Any] = queue.Queue()
        self.obs_by_time: dict[tuple[str, int], Any] = {}
        client.watch_observations(self._on_obs, omit_image=False)
        client.watch_status(self.statuses.put)

    def _on_obs(self, obs: Any) -> None:
        self.obs_by_time[(obs.episode_id, round(obs.sim_time * 1000))] = obs
        if len(self.obs_by_time) > OBS_BUFFER:
            for k in list(self.obs_by_time)[: OBS_BUFFER // 2]:
                self.obs_by_time.pop(k, None)

    def run_episode(self, scenario: str, seed: int, fmt: FrameFormat, wall_timeout_s: float) -> Episode:
        ep = Episode(seed, task_for(seed))
        watch = _PairingWatch(self, ep, fmt, f"record-{seed}")
        try:
            drive_episode(self.client, EpisodeSpec(scenario, seed, ep.task, watch.instruction_id,
                                                   max_wall_s=wall_timeout_s), watch,
                          clock="external")
        except EpisodeTimeoutError:
            ep.outcome = "wall-clock timeout"
        return ep

    def obs_at(self, episode_id: str, sim_time: float) -> Any | None:
        """The observation of this episode at this sim time (waits up to 0.1 s for it to arrive)."""
        key = round(sim_time * 1000)
        for _ in range(20):
            with self.client.cond:
                for k in (key, key - 1, key + 1):
                    obs = self.obs_by_time.get((episode_id, k))
                    if obs is not None:
                        return obs
            time.sleep(0.005)
        return None


class _PairingWatch:
    """EpisodeWatcher for the stack source: one frame per cerebellum tick of this episode."""

    def __init__(self, rec: StackRecorder, ep: Episode, fmt: FrameFormat, instruction_id: str) -> None:
        self.rec, self.ep, self.fmt = rec, ep, fmt
        self.instruction_id = instruction_id
        self.episode_id = ""
        self.limit_s = 60.0
        self.expert: Any = None

    def started(self, episode_id: str, arena: Any) -> None:
        self.episode_id = episode_id
        self.limit_s = float(arena.time_limit_s or 60.0)
        if self.rec.label == "expert":
            from cerebra.cli.expert import Expert, ExpertConfig

            self.expert = Expert(arena, ExpertConfig(search_first=self.rec.search_first))
        while not self.rec.statuses.empty():
            self.rec.statuses.get_nowait()

    def over(self) -> bool:
        while True:
            try:
                st = self.rec.statuses.get_nowait()
            except queue.Empty:
                return False
            ended = self._task_end(st)
            if st.episode_id != self.episode_id or (not st.instruction and ended is None):
                continue
            if st.instruction:
                obs = self.rec.obs_at(self.episode_id, st.sim_time)
                if obs is None:
                    continue
                gt = self.rec.client.ground_truth()
                self.ep.frames.append(frame(obs, self._action(st, obs, gt), self.ep.task, self.fmt))
            else:   # the task ended (the brain's done): the cerebellum stops the robot; no more frames
                gt = self.rec.client.ground_truth()
            self.ep.sim_time, self.ep.path_length = gt.sim_time, gt.path_length
            self.ep.outcome = ground_truth_outcome(gt, self.limit_s)
            if not self.ep.outcome and ended is not None and gt.at_rest:
                self.ep.outcome = ended   # stopped short of the target: not a success
            if self.ep.outcome:
                return True

    def _task_end(self, st: Any) -> str | None:
        """How this episode's task ended ("task succeeded: <reason>"), None while it runs (or not it)."""
        t = st.task
        if not st.HasField("task") or t.id != self.instruction_id or t.state in ACTIVE_TASK_STATES:
            return None
        return f"task {cerebellum_pb2.TaskState.Name(t.state).removeprefix('TASK_').lower()}: {t.reason}"

    def _action(self, st: Any, obs: Any, gt: Any) -> tuple[float, float]:
        """The recorded action: the cerebellum's twist, or the expert's command for the observed state
        (the sim's odometry is its true pose; the target's surface distance follows from the arena)."""
        if self.expert is None:
            return st.last_twist.linear_x, st.last_twist.angular_z
        o, tgt = obs.odom, self.expert.arena.target
        surface = math.hypot(tgt.x - o.x, tgt.y - o.y) - float(tgt.radius)
        obstacles = list(gt.obstacles) if self.expert.moving else None
        return self.expert.label(o.x, o.y, o.yaw, o.v, o.omega, surface, obs.sim_time, obstacles)

    def wrap_up(self) -> None:
        return None
