"""The pure decision logic: priority, clamp, ramp and its bypass, the footprint check, the hard avoid."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from cerebellum_helpers import box, view

from cerebra.cerebellum.actions import Cmd
from cerebra.cerebellum.control import Controller, Source, TickInput
from cerebra.cerebellum.safety import check_twist
from cerebra.cerebellum.scan import digest_scan
from cerebra.cerebellum.settings import CerebellumSettings

OPEN = view()  # nothing within range
ARENA = view(box(-2.0, -2.0, 2.0, 2.0))  # a 4 x 4 m box, robot in the middle


def cfg(**kw: Any) -> CerebellumSettings:
    """Settings from defaults and `kw` only (no environment, no command line)."""
    return CerebellumSettings.model_validate(kw)


def tick(ctl: Controller, now: float = 0.0, scan=ARENA, brain=None, instr=True, dark=False, obs_age=0.0,
         scan_age=0.0):
    return ctl.step(TickInput(now, instr, scan, obs_age, scan_age, brain, lambda: dark))


def settle(ctl: Controller, **kw):
    """Tick until the ramp has converged (10 s of ticks)."""
    d = None
    for i in range(100):
        d = tick(ctl, now=i * 0.1, **kw)
    return d


# ---- priority table --------------------------------------------------------------------------

def test_no_instruction_stops_even_with_a_fresh_brain_action():
    d = tick(Controller(cfg()), brain=Cmd(0.2, 0.0), instr=False)
    assert (d.cmd, d.source) == (Cmd(0, 0), Source.STOP)


def test_hard_avoid_overrides_the_brain():
    scan = view(box(0.30, -0.5, 0.6, 0.5))  # wall 0.30 m ahead
    d = tick(Controller(cfg()), scan=scan, brain=Cmd(0.26, 0.0))
    assert d.source is Source.HARD_AVOID and d.cmd.lin == 0.0 and d.cmd.ang > 0


def test_fresh_brain_action_is_used_then_fallback_without_one():
    ctl = Controller(cfg(accel_lin=0, accel_ang=0))
    d = tick(ctl, brain=Cmd(0.1, 0.3))
    assert d.source is Source.BRAIN and d.cmd == Cmd(0.1, 0.3)
    d = tick(ctl, now=0.1)
    assert d.source is Source.FALLBACK and d.cmd == Cmd(0.15, 0.0)


def test_dark_image_fallback_turns_in_place():
    d = tick(Controller(cfg(accel_lin=0, accel_ang=0)), dark=True)
    assert d.source is Source.FALLBACK and d.cmd == Cmd(0.0, 0.8) and d.reason == "dark_image"


@pytest.mark.parametrize("obs_age,scan_age,reason", [(0.6, 0.0, "no_observation"), (math.inf, 0.0, "no_observation"),
                                                     (0.1, 0.55, "stale_scan")])
def test_stale_observation_or_scan_stops(obs_age, scan_age, reason):
    d = tick(Controller(cfg()), brain=Cmd(0.2, 0), obs_age=obs_age, scan_age=scan_age)
    assert (d.cmd, d.source, d.reason) == (Cmd(0, 0), Source.STOP, reason)


def test_no_scan_at_all_stops():
    d = tick(Controller(cfg()), scan=None, brain=Cmd(0.2, 0))
    assert d.source is Source.STOP


def test_nan_in_scan_or_command_stops():
    r = np.full(360, 2.0)
    r[100] = np.nan
    d = tick(Controller(cfg()), scan=digest_scan(r, 0, math.radians(1), 0.12, 3.5, 0.0), brain=Cmd(0.2, 0))
    assert (d.source, d.reason) == (Source.STOP, "scan_nan")
    d = tick(Controller(cfg()), scan=digest_scan([], 0, math.radians(1), 0.12, 3.5, 0.0), brain=Cmd(0.2, 0))
    assert (d.source, d.reason) == (Source.STOP, "empty_scan")
    d = tick(Controller(cfg()), brain=Cmd(float("nan"), 0.0))
    assert (d.source, d.cmd) == (Source.STOP, Cmd(0, 0))


# ---- scale, clamp, ramp ----------------------------------------------------------------------

def test_scale_then_clamp_to_robot_limits():
    ctl = Controller(cfg(accel_lin=0, accel_ang=0, lin_scale=2.0, ang_scale=0.5, safety_check=False))
    assert tick(ctl, scan=OPEN, brain=Cmd(0.1, 1.0)).cmd == Cmd(0.2, 0.5)
    assert tick(ctl, scan=OPEN, brain=Cmd(5.5, -2.5)).cmd == Cmd(0.26, -1.25)
    ctl = Controller(cfg(accel_lin=0, accel_ang=0, safety_check=False))
    assert tick(ctl, scan=OPEN, brain=Cmd(-5.5, 2.5)).cmd == Cmd(-0.26, 1.82)


def test_ramp_limits_acceleration_and_deceleration():
    ctl = Controller(cfg(safety_check=False))
    lins = [tick(ctl, now=i * 0.1, scan=OPEN, brain=Cmd(0.26, 1.82)).cmd for i in range(8)]
    assert lins[0].lin == pytest.approx(0.05) and lins[0].ang == pytest.approx(0.2)
    assert lins[1].lin == pytest.approx(0.10)
    assert lins[-1].lin == pytest.approx(0.26)
    d = tick(ctl, now=0.8, scan=OPEN, brain=Cmd(0.0, 0.0))   # the brain asks to stop: a normal ramp down
    assert d.cmd.lin == pytest.approx(0.21) and d.source is Source.BRAIN


def test_ramp_zero_disables_it():
    ctl = Controller(cfg(accel_lin=0, accel_ang=0, safety_check=False))
    assert tick(ctl, scan=OPEN, brain=Cmd(0.26, 1.0)).cmd == Cmd(0.26, 1.0)


def test_stop_bypasses_the_ramp():
    ctl = Controller(cfg(safety_check=False))
    settle(ctl, scan=OPEN, brain=Cmd(0.26, 0.0))
    assert ctl.last.lin == pytest.approx(0.26)
    assert tick(ctl, now=11, scan=OPEN, instr=False).cmd == Cmd(0, 0)


def test_hard_avoid_stops_forward_motion_at_once():
    ctl = Controller(cfg())
    settle(ctl, scan=OPEN, brain=Cmd(0.26, 0.0))
    d = tick(ctl, now=11, scan=view(box(0.35, -1, 0.5, 1)), brain=Cmd(0.26, 0.0))
    assert d.source is Source.HARD_AVOID and d.cmd.lin == 0.0


def test_safety_slowdown_bypasses_the_ramp():
    ctl = Controller(cfg())
    settle(ctl, scan=OPEN, brain=Cmd(0.26, 0.0))
    # Obstacle ahead-left, outside the +-15 deg sector, in the footprint's path within the 1 s horizon.
    scan = view(circles=[(0.25, 0.14, 0.03)])
    assert scan.front_min > 0.40
    d = tick(ctl, now=11, scan=scan, brain=Cmd(0.26, 0.0))
    assert d.source is Source.SAFETY_SLOWDOWN
    assert d.cmd.lin < 0.26 - 0.05 - 1e-9   # dropped more than one ramp step


# ---- hard avoid side choice ------------------------------------------------------------------

def test_hard_avoid_turns_toward_the_more_open_side():
    wall_ahead = box(0.30, -0.5, 0.6, 0.5)
    right_close = view(wall_ahead + box(-1.0, -0.5, 1.0, -0.4))   # right side blocked at 0.4 m
    left_close = view(wall_ahead + box(-1.0, 0.4, 1.0, 0.5))
    d = tick(Controller(cfg(accel_ang=0)), scan=right_close)
    assert d.source is Source.HARD_AVOID and d.cmd.ang == pytest.approx(0.9)
    d = tick(Controller(cfg(accel_ang=0)), scan=left_close)
    assert d.source is Source.HARD_AVOID and d.cmd.ang == pytest.approx(-0.9)


def test_hard_avoid_keeps_its_side_until_the_front_is_clear():
    wall_ahead = box(0.30, -0.5, 0.6, 0.5)
    ctl = Controller(cfg(accel_ang=0))
    d = tick(ctl, scan=view(wall_ahead + box(-1.0, -0.5, 1.0, -0.45)))   # right a little closer: turn left
    assert d.cmd.ang > 0
    d = tick(ctl, now=0.1, scan=view(wall_ahead + box(-1.0, 0.45, 1.0, 0.5)))   # now left is closer
    assert d.source is Source.HARD_AVOID and d.cmd.ang > 0                   # no dithering
    tick(ctl, now=0.2, scan=OPEN)                                              # front clear: forget the side
    d = tick(ctl, now=0.3, scan=view(wall_ahead + box(-1.0, 0.45, 1.0, 0.5)))
    assert d.source is Source.HARD_AVOID and d.cmd.ang < 0


# ---- footprint check -------------------------------------------------------------------------

def test_obstacle_beside_the_front_sector_slows_or_stops_forward_motion():
    scan = view(circles=[(0.30, -0.12, 0.03)])   # ahead-right at ~22 deg: not in the +-15 deg sector
    assert scan.front_min > 0.40
    res = check_twist(0.26, 0.0, scan.points)
    assert res.scale < 0.7 and res.t_collision < 1.0
    # The same obstacle is harmless for a robot driving away from it.
    assert check_twist(-0.26, 0.0, scan.points).scale == 1.0


def test_reversing_into_a_wall_is_stopped():
    scan = view(box(-0.40, -1.0, -0.30, 1.0))   # wall 0.095 m behind the rear edge
    assert check_twist(-0.26, 0.0, scan.points).scale < 0.3
    assert check_twist(0.26, 0.0, scan.points).scale == 1.0
    d = tick(Controller(cfg(accel_lin=0, safety_escape=False)), scan=scan, brain=Cmd(-0.26, 0.0))
    assert d.source is Source.SAFETY_SLOWDOWN and d.cmd.lin > -0.08


def test_turning_next_to_a_wall_swings_the_rear_corner_into_it():
    # Wall parallel to the robot, 0.05 m from its left side: turning clockwise in place swings the
    # rear-left corner (radius 0.257 m) into it; counter-clockwise only swings the front (radius 0.173 m).
    scan = view([((-1.0, 0.205), (1.0, 0.205))])
    assert check_twist(0.0, -1.82, scan.points).scale < 0.6
    assert check_twist(0.0, 1.82, scan.points).scale == 1.0
    d = tick(Controller(cfg(accel_ang=0, safety_escape=False)), scan=scan, brain=Cmd(0.0, -1.82))
    assert d.source is Source.SAFETY_SLOWDOWN and abs(d.cmd.ang) < 1.1
    # Driving straight along it is fine.
    assert check_twist(0.26, 0.0, scan.points).scale == 1.0


def test_moving_away_from_an_obstacle_already_too_close_is_allowed():
    scan = view(box(0.09, -1.0, 0.2, 1.0))   # 1.3 cm ahead of the front edge
    assert check_twist(-0.1, 0.0, scan.points).scale == 1.0
    assert check_twist(0.1, 0.0, scan.points).scale == 0.0


def test_blocked_command_escapes_by_turning_toward_open_space():
    ctl = Controller(cfg(accel_lin=0, accel_ang=0))
    scan = view(circles=[(0.12, -0.19, 0.03)])  # touching distance off the right-front corner
    d = tick(ctl, scan=scan, brain=Cmd(0.26, -0.5))
    assert d.source is Source.HARD_AVOID and d.reason == "escape" and d.cmd.lin == 0 and d.cmd.ang != 0
    assert check_twist(d.cmd.lin, d.cmd.ang, scan.points).scale == 1.0
    d = tick(Controller(cfg(safety_escape=False)), scan=scan, brain=Cmd(0.26, -0.5))
    assert (d.source, d.cmd, d.reason) == (Source.SAFETY_SLOWDOWN, Cmd(0, 0), "blocked")


def test_escape_manoeuvre_when_turning_toward_the_open_side_is_blocked():
    # Right wall 4.5 cm from the body and an obstacle ahead-right: the left turn swings the rear-right
    # corner into the wall. The escape turns right first (rear swings clear), then backs off.
    scan = view([((-1.0, -0.225), (1.0, -0.225))], circles=[(0.14, -0.14, 0.03)])
    ctl = Controller(cfg(accel_lin=0, accel_ang=0))
    d = tick(ctl, scan=scan, brain=Cmd(0.2, 0.0))
    assert d.source is Source.HARD_AVOID and d.reason == "escape"
    assert check_twist(0.0, 0.9, scan.points).scale < 0.5
    assert d.cmd.lin == 0 and d.cmd.ang < 0
    for i in range(1, 11):   # the first phase lasts 1 s
        d = tick(ctl, now=0.1 * i, scan=scan, brain=Cmd(0.2, 0.0))
    assert d.reason == "escape" and d.cmd.lin < 0 and d.cmd.ang == 0
    assert tick(ctl, now=5.0, scan=scan, instr=False).source is Source.STOP   # a stop cancels it
    assert tick(ctl, now=5.1, scan=ARENA, brain=Cmd(0.2, 0.0)).source is Source.BRAIN


def test_open_space_leaves_the_command_alone():
    assert check_twist(0.26, 1.0, ARENA.points).scale == 1.0
    d = tick(Controller(cfg(accel_lin=0, accel_ang=0)), brain=Cmd(0.26, 0.3))
    assert d.source is Source.BRAIN and d.cmd == Cmd(0.26, 0.3)


def test_approach_scaling_keeps_the_path_and_slows_progressively():
    ctl = Controller(cfg(accel_lin=0, accel_ang=0, obstacle_distance_m=0.2))
    speeds = []
    for gap in (0.40, 0.25, 0.18):   # wall distance ahead of the front edge
        d = tick(ctl, scan=view(box(0.077 + gap, -1, 0.077 + gap + 0.1, 1)), brain=Cmd(0.26, 0.0))
        speeds.append(d.cmd.lin)
    assert speeds[0] == pytest.approx(0.26)
    assert speeds[0] >= speeds[1] > speeds[2] > 0
    # Too close to turn either way (the front corners would hit): the three-point escape backs off.
    d = tick(ctl, scan=view(box(0.077 + 0.08, -1, 0.257, 1)), brain=Cmd(0.26, 0.0))
    assert (d.source, d.reason) == (Source.HARD_AVOID, "escape") and d.cmd.lin < 0 and d.cmd.ang == 0
