"""The control decision of one tick, pure: observation digest + cached brain action + instruction -> twist.

Priority (SPEC section 2): no instruction -> stop; no/stale/broken scan -> stop;
lidar hard avoid; fresh brain action; local fallback. Then scale -> clamp -> ramp,
then the footprint check, whose slow-downs and stops bypass the ramp.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from enum import StrEnum

from .actions import ZERO, Cmd
from .safety import SafetyResult, check_twist
from .scan import ScanView
from .settings import CerebellumSettings

_BLOCKED_LIN = 0.01   # m/s: a scaled command slower than this (and _BLOCKED_ANG) is a stop
_BLOCKED_ANG = 0.05   # rad/s


class Source(StrEnum):
    STOP = "stop"
    HARD_AVOID = "hard_avoid"
    SAFETY_SLOWDOWN = "safety_slowdown"
    BRAIN = "brain"
    FALLBACK = "fallback"


@dataclass
class TickInput:
    now: float                          # loop clock (monotonic, or sim time in lockstep)
    has_instruction: bool
    scan: ScanView | None
    obs_age_s: float = math.inf         # time since the latest observation arrived
    scan_age_s: float = math.inf        # age of its scan
    brain: Cmd | None = None            # the fresh brain action, if any
    is_dark: Callable[[], bool] = lambda: False


@dataclass
class Decision:
    cmd: Cmd
    source: Source
    reason: str                         # why (e.g. no_instruction, stale_scan, obstacle_front, footprint)
    safety: SafetyResult | None = None
    intervention: str = ""              # "", hard_avoid, slowdown, blocked, escape, stop
    target: Cmd = ZERO                  # the command before the ramp and the footprint check


class Controller:
    """Holds the ramp state (last sent command); `step` is the whole tick decision."""

    def __init__(self, cfg: CerebellumSettings):
        self.cfg = cfg
        self.last: Cmd = ZERO
        self.last_t: float | None = None

    def reset(self) -> None:
        """Forget the ramp state (new episode): the robot starts from rest."""
        self.last = ZERO
        self.last_t = None

    def _dt(self, now: float) -> float:
        p = self.cfg.period_s
        if self.last_t is None:
            return p
        return min(max(now - self.last_t, 0.0), 2 * p)

    def _out(self, d: Decision, now: float) -> Decision:
        self.last, self.last_t = d.cmd, now
        return d

    def stop(self, now: float, reason: str, intervention: str = "") -> Decision:
        return self._out(Decision(ZERO, Source.STOP, reason, intervention=intervention), now)

    def scale_clamp(self, raw: Cmd) -> Cmd:
        c = self.cfg
        lin = max(-c.max_lin, min(c.max_lin, raw.lin * c.lin_scale))
        ang = max(-c.max_ang, min(c.max_ang, raw.ang * c.ang_scale))
        return Cmd(lin, ang)

    def ramp(self, target: Cmd, dt: float, lin_at_once: bool = False) -> Cmd:
        c = self.cfg

        def lim(prev: float, want: float, acc: float) -> float:
            if acc <= 0:
                return want
            step = acc * dt
            return max(prev - step, min(prev + step, want))

        lin = target.lin if lin_at_once else lim(self.last.lin, target.lin, c.accel_lin)
        return Cmd(lin, lim(self.last.ang, target.ang, c.accel_ang))

    def check(self, cmd: Cmd, scan: ScanView) -> SafetyResult:
        c = self.cfg
        return check_twist(cmd.lin, cmd.ang, scan.points, c.safety_horizon_s, c.safety_step_s, c.safety_margin_m)

    @staticmethod
    def _blocked(cmd: Cmd) -> bool:
        return abs(cmd.lin) < _BLOCKED_LIN and abs(cmd.ang) < _BLOCKED_ANG

    def _open_sign(self, scan: ScanView) -> float:
        """+1 (turn left, counter-clockwise) when the left sector is at least as open as the right."""
        return 1.0 if scan.left_min >= scan.right_min else -1.0

    def step(self, inp: TickInput) -> Decision:
        c, now, scan = self.cfg, inp.now, inp.scan
        if not inp.has_instruction:
            return self.stop(now, "no_instruction")
        if scan is None or not inp.obs_age_s <= c.obs_timeout_s:
            return self.stop(now, "no_observation", "stop")
        if not inp.scan_age_s <= c.scan_max_age_s:
            return self.stop(now, "stale_scan", "stop")
        if scan.has_nan:
            return self.stop(now, "scan_nan", "stop")

        if scan.front_min < c.obstacle_distance_m:
            source, reason, raw = Source.HARD_AVOID, "obstacle_front", Cmd(0.0, self._open_sign(scan) * c.avoid_ang)
        elif inp.brain is not None:
            source, reason, raw = Source.BRAIN, "brain", inp.brain
        elif inp.is_dark():
            source, reason, raw = Source.FALLBACK, "dark_image", Cmd(0.0, c.dark_ang)
        else:
            source, reason, raw = Source.FALLBACK, "no_fresh_action", Cmd(c.fallback_lin, 0.0)

        if not raw.finite:   # NaN/inf anywhere means stop (min/max would hide a NaN)
            return self.stop(now, "nan_command", "stop")
        target = self.scale_clamp(raw)
        # The hard avoid is a stop of the forward motion: it bypasses the linear ramp.
        cmd = self.ramp(target, self._dt(now), lin_at_once=source is Source.HARD_AVOID)
        intervention = "hard_avoid" if source is Source.HARD_AVOID else ""
        if not c.safety_check or cmd.is_zero:
            return self._out(Decision(cmd, source, reason, None, intervention, target), now)

        res = self.check(cmd, scan)
        if res.scale >= 1.0:
            return self._out(Decision(cmd, source, reason, res, intervention, target), now)
        scaled = Cmd(cmd.lin * res.scale, cmd.ang * res.scale)
        if not self._blocked(scaled):
            return self._out(Decision(scaled, Source.SAFETY_SLOWDOWN, "footprint", res, "slowdown", target), now)
        if c.safety_escape:
            sign = self._open_sign(scan)
            back = -min(abs(c.fallback_lin), 0.1) or -0.1
            for cand in (Cmd(0.0, sign * c.avoid_ang), Cmd(0.0, -sign * c.avoid_ang), Cmd(back, 0.0)):
                if cand == cmd:
                    continue
                r2 = self.check(cand, scan)
                esc = Cmd(cand.lin * r2.scale, cand.ang * r2.scale)
                if not self._blocked(esc):
                    return self._out(Decision(esc, Source.HARD_AVOID, "escape", r2, "escape", target), now)
        return self._out(Decision(ZERO, Source.SAFETY_SLOWDOWN, "blocked", res, "blocked", target), now)
