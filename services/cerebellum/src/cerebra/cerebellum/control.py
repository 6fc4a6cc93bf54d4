"""The control decision of one tick, pure: observation digest + cached brain action + instruction -> twist.

Priority (docs/CONTRACTS.md, cerebellum): no instruction -> stop; no/stale/broken scan -> stop;
lidar hard avoid; fresh brain action; local fallback. Then scale -> clamp -> ramp,
then the footprint check, whose slow-downs and stops bypass the ramp, then the moving-obstacle
check: a command that would meet a tracked moving obstacle is slowed, or replaced by the best
of stop / back away / turn away.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from enum import StrEnum

from cerebra.common.sources import SOURCE_NAMES

from .actions import ZERO, Cmd
from .pose import Pose
from .safety import SafetyResult, check_twist, moving_clearance
from .scan import ScanView
from .settings import CerebellumSettings
from .tracking import Motion, Tracker

_BLOCKED_LIN = 0.01   # m/s: a scaled command slower than this (and _BLOCKED_ANG) is a stop
_BLOCKED_ANG = 0.05   # rad/s
# A command slowed below this share of what was asked for is blocked (no endless creeping);
# turning in place is stricter: a slowed turn only ever gets slower as the corner nears the obstacle.
MIN_SCALE = 0.2
MIN_SCALE_TURN = 0.5
ESCAPE_PHASE_S = 1.0  # each phase of the escape manoeuvre
YIELD_SCALES = (0.75, 0.5, 0.25)  # slower along the same path, tried before an evasive move
# A tick later than this many control periods after the previous one (the loop is starved of CPU):
# the command is slowed by LATE_AFTER_PERIODS * period / gap, so the distance driven between two
# late ticks stays what two ticks on time allow.
LATE_AFTER_PERIODS = 2.0


# Intervention kinds (the safety_interventions_total label set).
# bad_scan: a scan whose geometry is unusable (not finite, inconsistent or oversized) stopped the robot;
# late_tick: the tick came late (LATE_AFTER_PERIODS) and the command was slowed.
INTERVENTIONS: tuple[str, ...] = ("hard_avoid", "slowdown", "blocked", "escape", "stop", "yield", "evade",
                                  "bad_scan", "late_tick")

# The names come from the proto enum, in its (priority) order.
_STOP, _HARD_AVOID, _SAFETY_SLOWDOWN, _BRAIN, _FALLBACK = SOURCE_NAMES


class Source(StrEnum):
    STOP = _STOP
    HARD_AVOID = _HARD_AVOID
    SAFETY_SLOWDOWN = _SAFETY_SLOWDOWN
    BRAIN = _BRAIN
    FALLBACK = _FALLBACK


@dataclass
class TickInput:
    now: float                          # loop clock (monotonic, or sim time in lockstep)
    has_instruction: bool
    scan: ScanView | None
    obs_age_s: float = math.inf         # time since the latest observation arrived
    scan_age_s: float = math.inf        # age of its scan
    brain: Cmd | None = None            # the fresh brain action, if any
    is_dark: Callable[[], bool] = lambda: False
    pose: Pose | None = None            # odometry pose of the scan (moving-obstacle tracking)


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
        self._escape: list[Cmd] = []          # remaining phases of an escape manoeuvre
        self._escape_until = 0.0
        self._avoid_sign: float | None = None  # hard-avoid turn direction, kept while it lasts
        self.tracker = Tracker()
        self.motion = Motion()                 # the moving hits of the latest scan

    def reset(self) -> None:
        """Forget the ramp state, any escape and the tracks (new episode): the robot starts from rest."""
        self.last = ZERO
        self.last_t = None
        self._escape = []
        self._avoid_sign = None
        self.tracker.reset()
        self.motion = Motion()

    def late_scale(self, now: float) -> float:
        """1.0 for a tick on time; below 1 for one that came more than LATE_AFTER_PERIODS periods late."""
        if self.last_t is None:
            return 1.0
        allowed = LATE_AFTER_PERIODS * self.cfg.period_s
        gap = now - self.last_t
        return 1.0 if gap <= allowed else allowed / gap

    def _dt(self, now: float) -> float:
        p = self.cfg.period_s
        if self.last_t is None:
            return p
        return min(max(now - self.last_t, 0.0), 2 * p)

    def _out(self, d: Decision, now: float) -> Decision:
        self.last, self.last_t = d.cmd, now
        return d

    def stop(self, now: float, reason: str, intervention: str = "") -> Decision:
        self._escape = []
        self._avoid_sign = None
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
    def _blocked(cmd: Cmd, asked: Cmd | None = None) -> bool:
        """Too slow to be worth sending: absolutely, or relative to the command `asked` for."""
        if abs(cmd.lin) < _BLOCKED_LIN and abs(cmd.ang) < _BLOCKED_ANG:
            return True
        if asked is None:
            return False
        ratio = max(abs(cmd.lin) / abs(asked.lin) if asked.lin else 0.0,
                    abs(cmd.ang) / abs(asked.ang) if asked.ang else 0.0)
        return ratio < (MIN_SCALE_TURN if abs(asked.lin) < _BLOCKED_LIN else MIN_SCALE)

    def _open_sign(self, scan: ScanView) -> float:
        """+1 (turn left, counter-clockwise) when the left sector is at least as open as the right."""
        return 1.0 if scan.left_min >= scan.right_min else -1.0

    def _run_escape(self, now: float, scan: ScanView) -> Decision | None:
        """Play the escape manoeuvre's current phase while it is safe; None when it is over."""
        while self._escape:
            cand = self._escape[0]
            if now < self._escape_until:
                r = self.check(cand, scan)
                cmd = Cmd(cand.lin * r.scale, cand.ang * r.scale)
                if not self._blocked(cmd, cand):
                    return self._out(Decision(cmd, Source.HARD_AVOID, "escape", r, "escape", cand), now)
            self._escape.pop(0)
            self._escape_until = now + ESCAPE_PHASE_S
        return None

    def step(self, inp: TickInput) -> Decision:
        """The whole tick decision: the priority table, then the moving-obstacle check on its command."""
        d = self._decide(inp)
        scan = inp.scan
        if d.source is Source.STOP or scan is None or not self.cfg.moving_obstacles:
            return d
        if inp.pose is None or not inp.pose.finite:
            self.motion = Motion()
        elif scan.stamp != self.tracker.stamp:   # a new scan (a re-tick on the same one keeps its motion)
            self.motion = self.tracker.update(scan.ranges, scan.unit_vectors(), inp.pose, scan.stamp)
        if self.motion.empty:
            return d
        y = self._yield(d, scan)
        return d if y is d else self._out(y, inp.now)

    def threat(self, cmd: Cmd) -> float:
        """Least predicted clearance to a moving obstacle that comes closer while driving `cmd`."""
        c, m = self.cfg, self.motion
        return moving_clearance(cmd.lin, cmd.ang, m.points, m.velocities, c.moving_horizon_s, c.safety_step_s)

    def _yield(self, d: Decision, scan: ScanView) -> Decision:
        """Keep clear of moving obstacles: the command as it is, slower on the same path, or the best
        (largest least clearance) of stop / back away / turn away / drive away that the scan allows."""
        c = self.cfg
        if self.threat(d.cmd) >= c.moving_margin_m:
            return d
        for k in YIELD_SCALES:
            cand = Cmd(d.cmd.lin * k, d.cmd.ang * k)
            if not self._blocked(cand, d.cmd) and self.check(cand, scan).scale >= 1.0 \
                    and self.threat(cand) >= c.moving_margin_m:
                return Decision(cand, Source.SAFETY_SLOWDOWN, "moving_obstacle", d.safety, "yield", d.target)
        best, best_score = ZERO, self.threat(ZERO)
        for cand in self._evasions():
            r = self.check(cand, scan)
            moved = Cmd(cand.lin * r.scale, cand.ang * r.scale)
            if r.scale < 1.0 and self._blocked(moved, cand):
                continue
            score = self.threat(moved)
            if score > best_score + 1e-6:
                best, best_score = moved, score
        if best.is_zero:
            return Decision(ZERO, Source.SAFETY_SLOWDOWN, "moving_obstacle", d.safety, "yield", d.target)
        return Decision(best, Source.HARD_AVOID, "evade", d.safety, "evade", d.target)

    def _evasions(self) -> list[Cmd]:
        """Candidate evasive moves, gentlest first: back away, turn away, drive away, and arcs of them."""
        c = self.cfg
        lin, ang = c.max_lin, c.avoid_ang
        out = [Cmd(-lin, 0.0), Cmd(0.0, ang), Cmd(0.0, -ang), Cmd(lin, 0.0)]
        out += [Cmd(sv * lin, sw * ang) for sv in (-1.0, 1.0) for sw in (1.0, -1.0)]
        return out

    def _decide(self, inp: TickInput) -> Decision:
        c, now, scan = self.cfg, inp.now, inp.scan
        if not inp.has_instruction:
            return self.stop(now, "no_instruction")
        if scan is None or not inp.obs_age_s <= c.obs_timeout_s:
            return self.stop(now, "no_observation", "stop")
        if not inp.scan_age_s <= c.scan_max_age_s:
            return self.stop(now, "stale_scan", "stop")
        if scan.fault:   # rays at unknown angles or ranges: the obstacle checks would see nothing
            return self.stop(now, "bad_scan", "bad_scan")
        if scan.has_nan or scan.n == 0:   # a broken sensor: never drive blind
            return self.stop(now, "scan_nan" if scan.has_nan else "empty_scan", "stop")

        if self._escape:
            d = self._run_escape(now, scan)
            if d is not None:
                return d

        if scan.front_min < c.obstacle_distance_m:
            # The side is chosen when the hard avoid starts and kept until the front is clear:
            # re-choosing every tick dithers left/right when both sides are about as open.
            if self._avoid_sign is None:
                self._avoid_sign = self._open_sign(scan)
            source, reason, raw = Source.HARD_AVOID, "obstacle_front", Cmd(0.0, self._avoid_sign * c.avoid_ang)
        elif inp.brain is not None:
            source, reason, raw = Source.BRAIN, "brain", inp.brain
        elif inp.is_dark():
            source, reason, raw = Source.FALLBACK, "dark_image", Cmd(0.0, c.dark_ang)
        else:
            source, reason, raw = Source.FALLBACK, "no_fresh_action", Cmd(c.fallback_lin, 0.0)
        if source is not Source.HARD_AVOID:
            self._avoid_sign = None

        if not raw.finite:   # NaN/inf anywhere means stop (min/max would hide a NaN)
            return self.stop(now, "nan_command", "stop")
        target = self.scale_clamp(raw)
        # The hard avoid is a stop of the forward motion: it bypasses the linear ramp.
        cmd = self.ramp(target, self._dt(now), lin_at_once=source is Source.HARD_AVOID)
        intervention = "hard_avoid" if source is Source.HARD_AVOID else ""
        late = self.late_scale(now)
        if late < 1.0 and not cmd.is_zero:   # starved ticks: drive no farther between them than on time
            cmd = Cmd(cmd.lin * late, cmd.ang * late)
            if source is not Source.HARD_AVOID:
                source, reason, intervention = Source.SAFETY_SLOWDOWN, "late_tick", "late_tick"
        if not c.safety_check or cmd.is_zero:
            return self._out(Decision(cmd, source, reason, None, intervention, target), now)

        res = self.check(cmd, scan)
        if res.scale >= 1.0:
            return self._out(Decision(cmd, source, reason, res, intervention, target), now)
        scaled = Cmd(cmd.lin * res.scale, cmd.ang * res.scale)
        if not self._blocked(scaled, target):
            return self._out(Decision(scaled, Source.SAFETY_SLOWDOWN, "footprint", res, "slowdown", target), now)
        if c.safety_escape:
            # First choice: turn in place toward the open side. When even that is blocked (a side
            # obstacle right next to the rear corner), a three-point turn: turn the other way (the
            # rear swings clear), back off (away from that obstacle), then turn toward the open side.
            sign = self._avoid_sign or self._open_sign(scan)
            turn = Cmd(0.0, sign * c.avoid_ang)
            if turn != cmd:
                r2 = self.check(turn, scan)
                esc = Cmd(turn.lin * r2.scale, turn.ang * r2.scale)
                if not self._blocked(esc, turn):
                    return self._out(Decision(esc, Source.HARD_AVOID, "escape", r2, "escape", target), now)
            back = -(min(abs(c.fallback_lin), 0.1) or 0.1)
            self._escape = [Cmd(0.0, -sign * c.avoid_ang), Cmd(back, 0.0), turn]
            self._escape_until = now + ESCAPE_PHASE_S
            d = self._run_escape(now, scan)
            if d is not None:
                return d
        return self._out(Decision(ZERO, Source.SAFETY_SLOWDOWN, "blocked", res, "blocked", target), now)
