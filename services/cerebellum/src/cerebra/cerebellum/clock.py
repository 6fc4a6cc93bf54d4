"""The two tick schedulers behind one interface: realtime (monotonic clock) and lockstep (sim time).

Everything that depends on the clock lives here, so the rest of the loop never asks which one runs.
Realtime: ticks at control_hz on time.monotonic(), each fired by the arrival of a fresh
observation (so the twist answers the newest scan at once), with a fallback on the monotonic grid
when none comes. Lockstep: one tick per observation on sim time.
"""

from __future__ import annotations

import concurrent.futures
import time
from typing import Any, Protocol

from .inputs import Instruction, LoopInputs, Timed
from .settings import CerebellumSettings

TICK_EARLY_FRAC = 0.3   # a fresh observation up to this much of a period early starts the tick
TICK_LATE_FRAC = 0.15   # without one, the tick waits at most this much of a period past due
# The arm: its observations come from a sim whose two-camera render (~30 ms of each 50 ms step) varies
# by several ms, and ticking on each arrival put that jitter into the control period. A narrow window
# keeps the period steady: the tick phase follows the sensor by at most this much a tick (a PLL with a
# bounded slew), and an observation that misses the window waits one tick (keep-latest).
NARROW_TICK_FRAC = 0.02
SAME_RATE_TOL = 0.1     # sensor period within this share of the control period = same rate
LOCKSTEP_TWIST_WAIT_S = 10.0
LOCKSTEP_BRAIN_GRACE_S = 5.0
JOIN_S = 5.0


class TickHost(Protocol):
    """What a scheduler needs from the loop it drives."""

    inputs: LoopInputs[Any]

    def instruction(self) -> Instruction: ...
    def sim_connected(self) -> bool: ...
    def robot_stopped(self) -> bool: ...
    def tick(self, now: float, rec: Any) -> object: ...


class Scheduler(Protocol):
    lockstep: bool
    twist_wait_s: float | None      # wait this long for each twist's ack; None = do not wait
    assume_stopped: bool            # the robot counts as stopped before the first twist
    join_timeout_s: float           # how long stopping waits for the loop thread

    def run(self, host: TickHost) -> None: ...
    def clock_of(self, rec: Timed) -> float: ...
    def observation_age(self, rec: Timed) -> float: ...
    def wall(self, elapsed_s: float) -> float | None: ...
    def await_brain(self, fut: concurrent.futures.Future[Any] | None) -> None: ...


def tick_wait(now: float, due: float, fresh_recv: float | None, early: float, late: float,
              same_rate: bool, last_tick: float | None = None) -> float:
    """Seconds until the realtime tick due at `due` fires (<= 0: now).

    `fresh_recv` is the arrival time of an observation not ticked yet (None when there is none).
    One that arrives within `early` before `due` or any time after fires the tick at once. One that
    came earlier still, when the sensor runs at the control rate (`same_rate`), moves the phase
    toward the sensor's so ticks lock onto arrivals within a few periods: if it came within half a
    period after the last tick (`last_tick`: it just missed that one) the tick fires `late` past due,
    else at the window's start, `early` before due. A faster sensor's is used on the grid at `due`.
    Without one the tick waits until `due + late` and then runs anyway.
    """
    if fresh_recv is not None and fresh_recv >= due - early:
        return 0.0
    if fresh_recv is not None and not same_rate:
        return due - now
    if fresh_recv is not None:
        missed_last = last_tick is not None and 0.0 <= fresh_recv - last_tick < (due - last_tick) / 2
        return (due + late if missed_last else due - early) - now
    return due + late - now


class RealtimeScheduler:
    """Event-driven on observation arrival, with a monotonic fallback.

    A tick is due one period after the last. It fires the moment a fresh observation arrives
    within [due - early, due + late], so the twist answers the newest scan at once and the tick
    follows the sensor's clock (see tick_wait for observations outside the window). With none by
    `due + late` (sim slow or gone) it fires anyway, the controller sees how old the last scan
    is, and the ticks stay on the monotonic grid.
    """

    lockstep = False
    twist_wait_s: float | None = None
    assume_stopped = False
    join_timeout_s = JOIN_S

    def __init__(self, period_s: float, early_frac: float = TICK_EARLY_FRAC,
                 late_frac: float = TICK_LATE_FRAC, two_way: bool = False) -> None:
        """`two_way`: an observation that just missed the last tick moves the phase later (tick_wait's
        `last_tick`). A narrow window needs it to lock; with the wide one it costs the mobile base its
        observation -> twist latency (measured: p99 4 ms -> 53 ms), so only the steady clock uses it."""
        self.period_s = period_s
        self.early_frac, self.late_frac = early_frac, late_frac
        self.two_way = two_way

    def run(self, host: TickHost) -> None:
        inputs, period = host.inputs, self.period_s
        early, late = self.early_frac * period, self.late_frac * period
        due = time.monotonic()
        last: float | None = None
        while inputs.running:
            rec, fresh = self._wait(inputs, due, early, late, last)
            if not inputs.running:
                break
            t = time.monotonic()
            last = t if self.two_way else None
            host.tick(t, rec)
            due = (t if fresh is not None else due) + period   # fallback ticks keep the grid
            if due < t:   # fell far behind (suspended?): resynchronise instead of bursting
                due = t + period

    def _wait(self, inputs: LoopInputs[Any], due: float, early: float, late: float,
              last: float | None) -> tuple[Timed | None, float | None]:
        """Block until the tick due at `due` fires: (observation to use, its arrival if fresh)."""
        with inputs.wake:
            while True:
                rec = inputs.latest
                fresh = rec.recv_mono if rec is not None and inputs.is_fresh(rec) else None
                ema = inputs.obs_period_ema
                same_rate = ema is not None and abs(ema - self.period_s) < SAME_RATE_TOL * self.period_s
                wait = tick_wait(time.monotonic(), due, fresh, early, late, same_rate, last)
                if wait <= 0 or not inputs.running:
                    return rec, fresh
                inputs.wake.wait(wait)   # woken early by a new observation

    def clock_of(self, rec: Timed) -> float:
        return rec.recv_mono

    def observation_age(self, rec: Timed) -> float:
        return time.monotonic() - rec.recv_mono

    def wall(self, elapsed_s: float) -> float | None:
        return elapsed_s

    def await_brain(self, fut: concurrent.futures.Future[Any] | None) -> None:
        """Never: the tick polls the request and goes on."""


class LockstepScheduler:
    """One tick per new observation (or instruction change) on sim time; idle without an instruction.

    A brain request that falls due is awaited, so a run is reproducible; wall-clock latencies
    mean nothing here and are not measured.
    """

    lockstep = True
    assume_stopped = True

    def __init__(self, watchdog_s: float, brain_timeout_s: float) -> None:
        self.watchdog_s = watchdog_s
        self.brain_wait_s = brain_timeout_s + LOCKSTEP_BRAIN_GRACE_S
        self.twist_wait_s: float | None = LOCKSTEP_TWIST_WAIT_S
        self.join_timeout_s = max(JOIN_S, brain_timeout_s + 2)

    def run(self, host: TickHost) -> None:
        inputs = host.inputs
        seen_gen: int | None = None
        while inputs.running:
            with inputs.wake:
                rec = inputs.latest
                if not inputs.is_fresh(rec) and host.instruction().gen == seen_gen:
                    inputs.wake.wait(self.watchdog_s)   # timeout with an instruction set = re-tick (lost observation)
                rec = inputs.latest
                instr = host.instruction()
            if not inputs.running:
                break
            seen_gen = instr.gen
            if rec is None or not host.sim_connected():
                continue
            if not instr.text and host.robot_stopped():
                inputs.last_ticked_seq = rec.seq   # idle: nothing to send, the sim waits
                continue
            host.tick(rec.sim_time, rec)

    def clock_of(self, rec: Timed) -> float:
        return rec.sim_time

    def observation_age(self, rec: Timed) -> float:
        return 0.0

    def wall(self, elapsed_s: float) -> float | None:
        return None

    def await_brain(self, fut: concurrent.futures.Future[Any] | None) -> None:
        if fut is None or fut.done():
            return
        try:
            fut.result(timeout=self.brain_wait_s)
        except (concurrent.futures.TimeoutError, concurrent.futures.CancelledError):
            pass


def make_scheduler(cfg: CerebellumSettings, period_s: float | None = None, steady: bool = False) -> Scheduler:
    """The settings' clock; realtime ticks every `period_s` (the settings' control period by default).

    `steady`: the realtime tick window is NARROW_TICK_FRAC of a period on both sides, so the period
    stays within it whatever the sensor's jitter (the arm), instead of following each arrival.
    """
    if cfg.lockstep:
        return LockstepScheduler(cfg.lockstep_watchdog_s, cfg.brain_timeout_s)
    if steady:
        return RealtimeScheduler(period_s or cfg.period_s, NARROW_TICK_FRAC, NARROW_TICK_FRAC, two_way=True)
    return RealtimeScheduler(period_s or cfg.period_s)
