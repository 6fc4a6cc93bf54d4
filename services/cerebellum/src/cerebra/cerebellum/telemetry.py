"""Per-tick accounting: Prometheus metrics, tick timing, the benchmark's records and the status snapshot."""

from __future__ import annotations

import time
from dataclasses import dataclass

from .clock import Scheduler
from .control import Decision, Source
from .coordinator import BrainStats, BrainStep
from .inputs import LoopInputs
from .metrics import Metrics
from .pose import Pose
from .scan import ScanView, lidar_reading
from .settings import CerebellumSettings
from .simlink import ObsRecord
from .status import Snapshot
from .tickcount import TickCount

MAX_RECORDED_SCANS = 2000


@dataclass(frozen=True)
class TickOutcome:
    """Everything one tick produced, handed to the recorder."""

    now: float               # loop clock
    started: float           # perf_counter() at the tick's start
    sent: float              # perf_counter() once the twist was handed over
    rec: ObsRecord | None
    decision: Decision
    brain: BrainStep
    sent_ok: bool


@dataclass
class TickRecord:
    """Per-tick timing for benchmarks (kept only when `record` is on)."""

    start: float
    obs_seq: int
    obs_recv: float
    sent: float
    compute_s: float
    source: str
    fresh_obs: bool
    scan: ScanView | None = None
    pose: Pose | None = None


class TickRecorder:
    """Accounts for each tick and builds the status snapshot it leaves behind."""

    def __init__(self, cfg: CerebellumSettings, metrics: Metrics, scheduler: Scheduler, inputs: LoopInputs[ObsRecord],
                 count: TickCount[ObsRecord], record: bool = False) -> None:
        self.cfg, self.metrics, self.scheduler, self.inputs, self.count = cfg, metrics, scheduler, inputs, count
        self.record = record
        self.records: list[TickRecord] = []

    def account(self, out: TickOutcome, brain: BrainStats, sim_connected: bool) -> Snapshot:
        m, rec, d = self.metrics, out.rec, out.decision
        compute = out.sent - out.started
        start_mono = time.monotonic() - (time.perf_counter() - out.started)
        timing = self.count.account(start_mono, compute, rec, out.sent_ok)
        period_ms, fresh = timing.period_ms, timing.fresh
        m.decisions.labels(d.source.value).inc()
        if d.intervention:
            m.safety.labels(d.intervention).inc()
        taken = out.brain.taken
        age = taken[1] if taken and d.source in (Source.BRAIN, Source.SAFETY_SLOWDOWN) else -1.0
        m.action_age.set(age)
        m.queued_actions.set(out.brain.queued)
        obs_age = -1.0 if rec is None else self.scheduler.observation_age(rec)
        m.obs_age.set(obs_age)
        if rec is not None:
            m.front_clearance.set(rec.scan.front_min)
            if self.record:
                self.records.append(TickRecord(start_mono, rec.seq, rec.recv_mono, time.monotonic(), compute,
                                               d.source.value, fresh,
                                               rec.scan if len(self.records) < MAX_RECORDED_SCANS else None,
                                               rec.pose))
        return self._snapshot(out, brain, sim_connected, age, obs_age, period_ms, compute)

    def _snapshot(self, out: TickOutcome, brain: BrainStats, sim_connected: bool, age: float, obs_age: float,
                  period_ms: float, compute: float) -> Snapshot:
        rec, d, instr, cfg = out.rec, out.decision, out.brain.instruction, self.cfg
        return Snapshot(
            instruction=instr.text, instruction_id=instr.id, instruction_set_at=instr.set_at,
            lin=d.cmd.lin, ang=d.cmd.ang, source=d.source.value, reason=d.reason,
            brain_latency_ms=brain.latency_ms, brain_action_age_s=age, last_brain_error=brain.error,
            lidar=lidar_reading(rec.scan if rec else None, cfg.obstacle_distance_m),
            control_hz=cfg.control_hz, last_period_ms=period_ms, last_compute_ms=compute * 1000.0,
            overruns=self.count.overruns, ticks=self.count.ticks, sim_connected=sim_connected,
            observation_age_s=obs_age, episode_id=rec.episode_id if rec else "",
            sim_time=rec.sim_time if rec else 0.0, brain_model=brain.model, queued_actions=out.brain.queued,
            brain_requests=brain.requests, brain_failures=brain.failures, lockstep=self.scheduler.lockstep,
            safety_scale=d.safety.scale if d.safety else 1.0, brain_outcomes=dict(brain.outcomes))
