"""The arm's eval episodes on a running stack: what is recorded from the streams, when one ends.

Each episode goes through the shared driver (episode.py): Stop -> Reset -> first observation ->
SetInstruction -> watch -> Stop. The watcher here ends it at the sim's first success
(GroundTruth.task_success_time, kept by the sim every step) or at the time limit, both in sim
time; the scores are computed from per-step records up to that time (armmetrics.py).
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field
from typing import Any

from cerebra.cli import armmetrics as am
from cerebra.cli.episode import DrivenEpisode, EpisodeSpec, drive_episode
from cerebra.cli.stackclient import StackClient, StackError
from cerebra.common.arm import ARM

GT_POLL_S = 0.1    # ground-truth poll period, wall s (the sim keeps the first success time: a late look only
                   # runs a few more steps, which are not counted)
TICKS_SETTLE_S = 5.0  # how long to wait for the status of the ticks before the end
RERUNS = 2         # lockstep: an episode whose records have gaps is run again this many times at most


def counts_of(st: Any) -> am.TickCounts:
    return am.TickCounts(round(float(st.sim_time), 6), str(st.instruction_id),
                         {str(k): int(v) for k, v in st.interventions.items()},
                         {str(k): int(v) for k, v in st.brain_outcomes.items()})


@dataclass
class ArmRecords:
    """What the streams said about one episode."""

    steps: list[am.Step] = field(default_factory=list)
    ticks: list[am.TickCounts] = field(default_factory=list)
    last_seq: int | None = None
    obs_gaps: int = 0


class ArmRecorder:
    """Consumer of the two streams (its callbacks run with the client's condition held)."""

    def __init__(self) -> None:
        self.episodes: dict[str, ArmRecords] = {}

    def _records(self, ep: str) -> ArmRecords:
        return self.episodes.setdefault(ep, ArmRecords())

    def on_obs(self, obs: Any) -> None:
        rec = self._records(obs.episode_id)
        if rec.last_seq is not None and obs.seq > rec.last_seq + 1:
            rec.obs_gaps += int(obs.seq - rec.last_seq - 1)
        rec.last_seq = obs.seq
        eef = am.eef_position(list(obs.state.names), list(obs.state.values))
        rec.steps.append(am.Step(round(float(obs.sim_time), 6), True, tuple(obs.table_contacts), eef))

    def on_status(self, st: Any) -> None:
        if st.instruction_id:
            self._records(st.episode_id).ticks.append(counts_of(st))

    def latest_t(self, client: StackClient, ep: str) -> float:
        with client.cond:
            rec = self.episodes.get(ep)
            return rec.steps[-1].t if rec and rec.steps else -1.0

    def has_tick(self, client: StackClient, ep: str, iid: str, t: float) -> bool:
        with client.cond:
            rec = self.episodes.get(ep)
            return rec is not None and any(k.instruction_id == iid and k.t >= t - am.EPS_S for k in rec.ticks)

    def forget(self, client: StackClient, ep: str) -> ArmRecords:
        with client.cond:
            return self.episodes.pop(ep, ArmRecords())


class ArmWatch:
    """Decides the end of one arm episode on sim time (an EpisodeWatcher for drive_episode)."""

    def __init__(self, client: StackClient, recorder: ArmRecorder, spec: EpisodeSpec, period_s: float) -> None:
        self.client, self.recorder, self.spec, self.period_s = client, recorder, spec, period_s
        self.episode_id = ""
        self.limit_s = 0.0
        self.workspace = ARM.workspace   # the episode's own, from its arena, once started
        self.baseline = am.TickCounts(0.0, "")
        self.success_time = -1.0
        self.end_t: float | None = None
        self._next_gt = 0.0

    def started(self, episode_id: str, arena: Any) -> None:
        self.episode_id = episode_id
        self.limit_s = float(self.spec.time_limit_s or arena.time_limit_s or ARM.time_limit_s[self.spec.scenario])
        self.workspace = am.workspace_of(arena)
        self.baseline = counts_of(self.client.status())  # stopped and settled: nothing moves now

    def _poll(self) -> None:
        gt = self.client.ground_truth()
        if gt.episode_id == self.episode_id and gt.task_success_time >= 0:
            self.success_time = float(gt.task_success_time)
        self._next_gt = time.monotonic() + GT_POLL_S

    def over(self) -> bool:
        latest = self.recorder.latest_t(self.client, self.episode_id)
        if self.end_t is None:
            at_limit = latest >= self.limit_s - am.EPS_S
            if at_limit or time.monotonic() >= self._next_gt:
                self._poll()  # at the limit: a fresh look, so a success just before it counts
            success, end_t = am.end_time(self.success_time, self.limit_s)
            if success or at_limit:
                self.end_t = end_t
        return self.end_t is not None and latest >= self.end_t - am.EPS_S

    def wrap_up(self) -> None:
        """Let the cerebellum's status for the last tick before the end arrive."""
        assert self.end_t is not None
        if self.end_t < self.period_s - am.EPS_S:
            return  # no tick acted in this episode
        deadline = time.monotonic() + TICKS_SETTLE_S
        want = self.end_t - self.period_s
        while time.monotonic() < deadline and not self.recorder.has_tick(
                self.client, self.episode_id, self.spec.instruction_id, want):
            self.client.wait(0.02)

    def result(self, rec: ArmRecords) -> am.ArmEpisodeResult:
        last = am.last_tick_before(rec.ticks, self.spec.instruction_id, self.end_t or self.limit_s, self.period_s)
        steps = [s.within(self.workspace) for s in rec.steps]
        return am.score(self.spec.scenario, self.spec.seed, self.episode_id, self.limit_s, self.success_time,
                        steps, self.baseline, last, self.period_s)


@dataclass
class ArmRun:
    result: am.ArmEpisodeResult
    wall_s: float
    obs_gaps: int


class ArmEvaluator:
    """Runs arm eval episodes on a stack; in lockstep an episode whose records have gaps is run again."""

    def __init__(self, sim_addr: str, cerebellum_addr: str, clock: str, instruction: str,
                 max_wall_s: float = 0.0, time_limit_s: float = 0.0) -> None:
        self.clock, self.instruction = clock, instruction
        self.max_wall_s, self.time_limit_s = max_wall_s, time_limit_s
        self.client = StackClient(sim_addr, cerebellum_addr)
        spec = self.client.robot_spec()
        if spec.kind != ARM.kind:
            self.client.close()
            raise StackError(f"the sim at {sim_addr} serves a {spec.kind or 'mobile_base'} ({spec.name}), "
                             "not the arm these scenarios need")
        self.client.ensure_reachable()
        self.period_s = float(spec.action.control_period_s or ARM.control_period_s)
        self.recorder = ArmRecorder()
        self.client.watch_observations(self.recorder.on_obs, omit_image=True)
        self.client.watch_status(self.recorder.on_status)

    def close(self) -> None:
        self.client.close()

    def run_episode(self, scenario: str, seed: int) -> ArmRun:
        for attempt in range(RERUNS + 1):
            run, stale = self._attempt(scenario, seed, attempt)
            if stale:
                print(f"warning: {scenario}/{seed}: a tick used the previous episode; running it again",
                      file=sys.stderr)
            elif run.obs_gaps and self.clock == "lockstep" and attempt < RERUNS:
                print(f"warning: {scenario}/{seed}: {run.obs_gaps} observations missed; running it again",
                      file=sys.stderr)
            else:
                return run
        raise StackError(f"episode {scenario}/{seed}: the cerebellum kept ticking on the previous episode")

    def _attempt(self, scenario: str, seed: int, attempt: int) -> tuple[ArmRun, bool]:
        """One run -> (run, whether a tick of its instruction used the previous episode's observation)."""
        spec = EpisodeSpec(scenario, seed, self.instruction, f"eval-{seed}-{attempt}", self.time_limit_s,
                           self.max_wall_s)
        watch = ArmWatch(self.client, self.recorder, spec, self.period_s)
        driven: DrivenEpisode = drive_episode(self.client, spec, watch, self.clock)
        rec = self.recorder.forget(self.client, driven.episode_id)
        old = self.recorder.forget(self.client, driven.previous_episode_id)
        stale = driven.previous_episode_id != driven.episode_id and any(
            k.instruction_id == driven.instruction_id for k in old.ticks)
        return ArmRun(watch.result(rec), driven.wall_s, rec.obs_gaps), stale
