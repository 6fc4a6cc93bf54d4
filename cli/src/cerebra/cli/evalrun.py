"""`cerebra eval`'s episodes: what is recorded from the streams, when an episode ends, its trace.

Every observation's odometry (StreamObservations) and every control tick's decision source
(WatchStatus) are recorded per episode, and the end of an episode is decided on sim time from
those records (evalmetrics.py), so in lockstep the same command gives the same JSON (bar wall
time and the wall-clock brain latencies).
"""

from __future__ import annotations

import json
import math
import sys
import time
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any

import grpc

from cerebra.cli import evalmetrics as em
from cerebra.cli.episode import DrivenEpisode, EpisodeSpec, drive_episode
from cerebra.cli.planning import shortest_path_length
from cerebra.cli.stackclient import StackClient, StackError
from cerebra.common.robot import MOBILE_BASE
from cerebra.common.sources import source_name
from cerebra.v1 import cerebellum_pb2

# Ground-truth poll period while an episode runs (wall s). Contacts end an episode at their sim time and
# the trace is scored on sim time, so a later look changes no figure; each poll costs the sim a lock and a
# message on the lockstep path, so not every tick.
GT_POLL_S = 0.2
TICKS_SETTLE_S = 5.0  # how long to wait for the status of the ticks before the end


@dataclass
class EpisodeRecords:
    """What the streams said about one episode."""

    samples: list[em.Sample] = field(default_factory=list)
    last_seq: int | None = None
    obs_gaps: int = 0
    ticks: dict[float, tuple[str, str]] = field(default_factory=dict)  # sim_time -> (source, instruction id)
    brain: list[tuple[float, float, str]] = field(default_factory=list)  # (sim_time, ms, instruction id)
    # (sim_time, brain request outcomes new since the previous status, instruction id)
    outcomes: list[tuple[float, dict[str, int], str]] = field(default_factory=list)
    ticks_missed: int = 0
    done: dict[str, tuple[float, str]] = field(default_factory=dict)   # instruction id -> brain's done (sim time, reason)


def new_outcomes(before: dict[str, int] | None, now: dict[str, int]) -> dict[str, int]:
    """Brain request outcomes counted since `before` (nothing for the first status seen, or after
    a cerebellum restart set its counters back)."""
    if before is None:
        return {}
    return {k: v - before.get(k, 0) for k, v in now.items() if v > before.get(k, 0)}


class Recorder:
    """Consumer of the two streams: per-episode records (callbacks run with the client's condition held)."""

    def __init__(self) -> None:
        self.episodes: dict[str, EpisodeRecords] = {}
        self._last_counts: tuple[int, int] | None = None
        self._last_tick_count: int | None = None
        self._last_outcomes: dict[str, int] | None = None

    def _records(self, ep: str) -> EpisodeRecords:
        return self.episodes.setdefault(ep, EpisodeRecords())

    def on_obs(self, obs: Any) -> None:
        o = obs.odom
        rec = self._records(obs.episode_id)
        if rec.last_seq is not None and obs.seq > rec.last_seq + 1:
            rec.obs_gaps += int(obs.seq - rec.last_seq - 1)
        rec.last_seq = obs.seq
        rec.samples.append(em.Sample(obs.sim_time, o.x, o.y, o.yaw, o.v, o.omega))

    def on_status(self, st: Any) -> None:
        rec = self._records(st.episode_id)
        t = st.task
        if st.HasField("task") and t.state == cerebellum_pb2.TASK_SUCCEEDED and t.done_by == "brain":
            rec.done.setdefault(t.id, (st.sim_time, t.reason))
        if st.instruction_id:
            rec.ticks[round(st.sim_time, 6)] = (source_name(st.source) or "unspecified", st.instruction_id)
        counts = (st.brain_requests, st.brain_failures)
        prev = self._last_counts
        if prev is not None and counts[0] > prev[0] and counts[1] == prev[1] and st.brain_latency_ms > 0:
            rec.brain.append((st.sim_time, st.brain_latency_ms, st.instruction_id))
        self._last_counts = counts
        outcomes = {str(k): int(v) for k, v in st.brain_outcomes.items()}
        new = new_outcomes(self._last_outcomes, outcomes)
        if new:
            rec.outcomes.append((st.sim_time, new, st.instruction_id))
        self._last_outcomes = outcomes
        # A watcher that falls 256 ticks behind loses the oldest statuses: count what we missed.
        n = st.loop.ticks
        if self._last_tick_count is not None and n > self._last_tick_count + 1 and st.instruction_id:
            rec.ticks_missed += int(n - self._last_tick_count - 1)
        self._last_tick_count = n

    def samples(self, client: StackClient, ep: str, start: int = 0) -> list[em.Sample]:
        """The episode's samples from index `start` on."""
        with client.cond:
            rec = self.episodes.get(ep)
            return rec.samples[start:] if rec else []

    def ticks(self, client: StackClient, ep: str) -> dict[float, tuple[str, str]]:
        with client.cond:
            rec = self.episodes.get(ep)
            return dict(rec.ticks) if rec else {}

    def done(self, client: StackClient, ep: str, instruction_id: str) -> tuple[float, str] | None:
        with client.cond:
            rec = self.episodes.get(ep)
            return rec.done.get(instruction_id) if rec else None

    def forget(self, client: StackClient, ep: str) -> EpisodeRecords:
        with client.cond:
            return self.episodes.pop(ep, EpisodeRecords())


@dataclass
class EpisodeRun:
    trace: em.Trace
    arena: Any  # sim_pb2.Arena
    result: em.EpisodeResult
    wall_s: float
    obs_gaps: int
    ticks_missed: int = 0
    brain_debug: dict[str, Any] | None = None  # the brain's debug object at the episode's end (for the plot)


def final_brain_debug(client: StackClient, episode_id: str) -> dict[str, Any] | None:
    """The brain's latest debug object of `episode_id` (cerebellum GetBrainDebug, docs/CONTRACTS.md), or None:
    none this episode, not a JSON object, or a cerebellum that cannot say (it only feeds the plot)."""
    if client.cb is None:
        return None
    try:
        d = client.cb.GetBrainDebug(cerebellum_pb2.GetBrainDebugRequest(), timeout=10)
        value = json.loads(d.json) if d.json and d.episode_id == episode_id else None
    except (grpc.RpcError, ValueError):
        return None
    return value if isinstance(value, dict) else None


def spl_reference(arena: Any, reach: float) -> float:
    """SPL reference: static geometry (moving obstacles of stage3 are left out: they move away)."""
    ref = type(arena)()
    ref.CopyFrom(arena)
    del ref.obstacles[:]
    ref.obstacles.extend([o for o in arena.obstacles if not o.moving])
    return shortest_path_length(ref, reach=reach)


# The SPL reference (an A* over the arena, seconds of CPU) is planned beside the running episode, not
# before its instruction: a lockstep stack would wait for it. Only the score needs it.
_PLANNER = ThreadPoolExecutor(1, thread_name_prefix="eval-spl")


def contact(c: Any, moving: set[str]) -> em.Contact:
    """A sim Collision as scored: who it was with and the physics state of its first step."""
    other = getattr(c, "with")
    return em.Contact(c.sim_time, other, other in moving, robot_v=(c.robot_vx, c.robot_vy),
                      other_v=(c.other_vx, c.other_vy), normal=(c.normal_x, c.normal_y))


class EvalWatch:
    """Decides the end of one eval episode on sim time; collects the contacts."""

    def __init__(self, client: StackClient, recorder: Recorder, spec: EpisodeSpec) -> None:
        self.client, self.recorder, self.spec = client, recorder, spec
        self.episode_id = ""
        self.probe: em.Trace | None = None
        self.t_contact = math.inf
        self.end_t: float | None = None
        self.hold_t: float | None = None   # after an arrival: wait until this sim time for the brain's done
        self._next_gt = 0.0
        self._checked = 0             # samples looked at so far
        self._last_t = -math.inf      # sim time of the latest sample
        self._shortest: Future[float] | None = None   # the SPL reference, planned beside the episode

    def started(self, episode_id: str, arena: Any) -> None:
        self.episode_id = episode_id
        reach = self.client.ground_truth().reach or MOBILE_BASE.reach_m
        limit = float(self.spec.time_limit_s or arena.time_limit_s or 60.0)
        self._shortest = _PLANNER.submit(spl_reference, arena, reach)
        self.probe = em.Trace(self.spec.scenario, self.spec.seed, episode_id, arena.target.x, arena.target.y,
                              arena.target.radius, reach, limit, math.nan)   # shortest_path_m: in trace()

    def over(self) -> bool:
        assert self.probe is not None
        ep, limit = self.episode_id, self.probe.time_limit_s
        new = self.recorder.samples(self.client, ep, self._checked)   # only those not checked yet
        for s in new:
            if self.end_t is not None:
                break
            if s.t >= self.t_contact or em.is_reached(self.probe, s) or s.t >= limit - 1e-9:
                self.end_t = min(s.t, self.t_contact)
                if em.is_reached(self.probe, s) and s.t < self.t_contact:
                    self.hold_t = min(s.t + em.DONE_GRACE_S, limit)
        self._checked += len(new)
        if new:
            self._last_t = new[-1].t
        now = time.monotonic()
        if self.end_t is None and now >= self._next_gt:
            gt = self.client.ground_truth()
            if gt.episode_id == ep and gt.collisions:
                self.t_contact = gt.collisions[0].sim_time
                self.end_t = self.t_contact if self._last_t >= self.t_contact else None
            self._next_gt = now + GT_POLL_S
        if self.end_t is None or self._last_t < self.end_t:
            return False
        return self.hold_t is None or self._last_t >= self.hold_t or \
            self.recorder.done(self.client, ep, self.spec.instruction_id) is not None

    def wrap_up(self) -> None:
        """Let the cerebellum's status for the ticks before the end arrive."""
        assert self.end_t is not None
        end_t = self.end_t
        deadline = time.monotonic() + TICKS_SETTLE_S
        while time.monotonic() < deadline:
            if any(t >= end_t - 0.1 - 1e-6 for t in self.recorder.ticks(self.client, self.episode_id)):
                break
            if self.recorder.done(self.client, self.episode_id, self.spec.instruction_id) is not None:
                break   # the task ended (the brain's done): no tick on the instruction after that
            self.client.wait(0.02)

    def trace(self, driven: DrivenEpisode, rec: EpisodeRecords) -> em.Trace:
        assert self.probe is not None
        gt = self.client.ground_truth()
        arena, ep, iid = driven.arena, driven.episode_id, driven.instruction_id
        moving = {o.name for o in gt.obstacles if o.moving} | {o.name for o in arena.obstacles if o.moving}
        contacts = [contact(c, moving) for c in gt.collisions] if gt.episode_id == ep else []
        p = self.probe
        assert self._shortest is not None
        return em.Trace(
            p.scenario, p.seed, ep, p.target_x, p.target_y, p.target_radius, p.reach, p.time_limit_s,
            self._shortest.result(),
            start=(round(arena.start.x, 4), round(arena.start.y, 4), round(arena.start.yaw, 4)),
            samples=rec.samples, contacts=contacts,
            ticks=[em.Tick(t, src) for t, (src, i) in sorted(rec.ticks.items()) if i == iid],
            brain_latencies_ms=[(t, ms) for t, ms, i in rec.brain if i == iid],
            brain_outcomes=[(t, new) for t, new, i in rec.outcomes if i == iid], brain_done=rec.done.get(iid))


class Evaluator:
    """Runs eval episodes on a stack; an episode whose records are incomplete is run again."""

    def __init__(self, sim_addr: str, cerebellum_addr: str, clock: str, instruction: str,
                 max_wall_s: float = 0.0, time_limit_s: float = 0.0) -> None:
        self.clock, self.instruction = clock, instruction
        self.max_wall_s, self.time_limit_s = max_wall_s, time_limit_s
        self.client = StackClient(sim_addr, cerebellum_addr)
        self.recorder = Recorder()
        self.client.watch_observations(self.recorder.on_obs, omit_image=True)
        self.client.watch_status(self.recorder.on_status)

    def close(self) -> None:
        self.client.close()

    def run_episode(self, scenario: str, seed: int) -> EpisodeRun:
        attempt = 0
        while True:
            run, stale = self._attempt(scenario, seed)
            if run.obs_gaps and self.clock == "lockstep" and attempt < 2:
                # This process's stream fell behind (the sim keeps only the newest observation per
                # watcher); the trajectory is deterministic, so a rerun records it whole.
                print(f"warning: {scenario}/{seed}: {run.obs_gaps} observations missed; running it again",
                      file=sys.stderr)
            elif stale:
                if attempt >= 3:
                    raise StackError(f"episode {scenario}/{seed}: the cerebellum kept ticking on the old episode")
                print(f"warning: {scenario}/{seed}: first tick used the previous episode; running it again",
                      file=sys.stderr)
            else:
                return run
            attempt += 1

    def _attempt(self, scenario: str, seed: int) -> tuple[EpisodeRun, bool]:
        """One run of the episode -> (run, whether the cerebellum's first tick used the previous episode)."""
        spec = EpisodeSpec(scenario, seed, self.instruction, f"eval-{seed}", self.time_limit_s, self.max_wall_s)
        watch = EvalWatch(self.client, self.recorder, spec)
        driven = drive_episode(self.client, spec, watch, self.clock)
        rec = self.recorder.forget(self.client, driven.episode_id)
        trace = watch.trace(driven, rec)
        old = driven.previous_episode_id
        stale = old != driven.episode_id and any(
            i == driven.instruction_id for _, i in self.recorder.ticks(self.client, old).values())
        run = EpisodeRun(trace, driven.arena, em.score(trace), driven.wall_s, rec.obs_gaps, rec.ticks_missed,
                         final_brain_debug(self.client, driven.episode_id))
        return run, stale
