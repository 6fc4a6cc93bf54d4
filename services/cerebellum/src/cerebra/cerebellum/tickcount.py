"""One tick accounting for every loop: the tick count, the period since the previous tick with wall-clock
overruns, the tick's compute time and the observation -> command latency.

LoopBase owns one `TickCount`; each robot's loop calls `account` once per tick, after its command went out.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

from .clock import Scheduler
from .inputs import LoopInputs, Timed
from .metrics import Metrics

OVERRUN_FACTOR = 1.5     # a tick period beyond this many nominal periods is an overrun


@dataclass(frozen=True)
class TickTiming:
    """What the accounting found about one tick."""

    period_ms: float     # since the previous tick started (0 for the first)
    fresh: bool          # the tick's observation was not ticked on before


class TickCount[R: Timed]:
    def __init__(self, metrics: Metrics, scheduler: Scheduler, inputs: LoopInputs[R], period_s: float) -> None:
        self.metrics, self.scheduler, self.inputs, self.period_s = metrics, scheduler, inputs, period_s
        self.ticks = 0
        self.overruns = 0
        self._last_start: float | None = None

    def account(self, start_mono: float, compute_s: float, rec: R | None, sent_ok: bool) -> TickTiming:
        """One tick that started at `start_mono` (time.monotonic()) and took `compute_s` up to the hand-over.
        The obs -> command latency counts only a fresh observation whose command landed."""
        period_ms = self._period(start_mono)
        self.ticks += 1
        fresh = self.inputs.is_fresh(rec)
        if rec is not None:
            self.inputs.last_ticked_seq = rec.seq
            o2t = self.scheduler.wall(time.monotonic() - rec.recv_mono)
            if fresh and sent_ok and o2t is not None:
                self.metrics.obs_to_twist.observe(o2t)
        self.metrics.tick_compute.observe(compute_s)
        return TickTiming(period_ms, fresh)

    def _period(self, start_mono: float) -> float:
        """Milliseconds since the previous tick started (0 for the first); wall-clock overruns counted."""
        last, self._last_start = self._last_start, start_mono
        if last is None:
            return 0.0
        period = self.scheduler.wall(start_mono - last)
        if period is not None:
            self.metrics.tick_period.observe(period)
            if period > OVERRUN_FACTOR * self.period_s:
                self.overruns += 1
                self.metrics.tick_overruns.inc()
        return (start_mono - last) * 1000.0
