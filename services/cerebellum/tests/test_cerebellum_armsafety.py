"""The arm's hard safety layer (armsafety.py), without processes: what reaches the arm for a proposal."""

from __future__ import annotations

import math

import pytest

from cerebra.cerebellum.armsafety import (
    CLIPPED,
    NONFINITE,
    RATE_LIMIT,
    TABLE_CONTACT,
    TABLE_HEIGHT,
    WATCHDOG,
    WORKSPACE,
    GuardInput,
    GuardState,
    arm_limits,
    guard,
)
from cerebra.common.arm import ARM

LIM = arm_limits(ARM.action_names, ARM.action_low, ARM.action_high)
ZERO = (0.0,) * 7
MID = (0.0, 0.0, 1.1)            # well inside the workspace, 30 cm above the table
S = ARM.osc_pos_scale_m


def act(dx: float = 0.0, dy: float = 0.0, dz: float = 0.0, grip: float = 0.0) -> tuple[float, ...]:
    return (dx, dy, dz, 0.0, 0.0, 0.0, grip)


def run(proposal, eef=MID, contact=False, last=ZERO, backoff=0):
    return guard(GuardInput(proposal, eef, contact), GuardState(last, backoff), LIM)


def test_a_gentle_brain_action_passes_unchanged():
    g = run(act(0.2, -0.1, 0.3, -1.0))
    assert g.action == act(0.2, -0.1, 0.3, -1.0) and g.kinds == ()


def test_nan_or_inf_anywhere_sends_the_zero_action():
    for bad in (math.nan, math.inf, -math.inf):
        g = run(act(0.1, 0.0, 0.0, bad))
        assert g.action == ZERO and g.kinds == (NONFINITE,)


def test_no_fresh_action_holds_the_pose_with_the_zero_action():
    assert run(None).action == ZERO and run(None).kinds == (WATCHDOG,)
    # No observation to check an action against is the same: hold.
    g = run(act(0.2), eef=None)
    assert g.action == ZERO and g.kinds == (WATCHDOG,)


def test_out_of_bounds_values_are_clipped_to_the_spec():
    g = run(act(0.3, 0.0, 0.0, 5.0), last=act(0.3, 0.0, 0.0, 1.0))
    assert g.action == act(0.3, 0.0, 0.0, 1.0) and g.kinds == (CLIPPED,)


def test_a_jump_is_spread_over_steps_at_the_rate_cap():
    cap = LIM.rate_cap[0]
    g = run(act(1.0, -1.0))
    assert g.action[:2] == (cap, -cap) and g.kinds == (RATE_LIMIT,)
    assert run(act(1.0, -1.0), last=g.action).action[:2] == (min(1.0, 2 * cap), max(-1.0, -2 * cap))


def test_the_gripper_may_flip_from_open_to_closed_in_one_step():
    g = run(act(grip=ARM.gripper_close), last=act(grip=ARM.gripper_open))
    assert g.action[6] == ARM.gripper_close and g.kinds == ()


def test_motion_out_of_the_workspace_is_removed_but_motion_along_it_kept():
    edge_x = ARM.workspace.high[0] - ARM.workspace_margin_m
    eef = (edge_x - 0.01, 0.0, 1.1)             # 1 cm inside the kept box along +x
    g = run(act(0.5, 0.4, 0.0), eef=eef, last=act(0.5, 0.4, 0.0))
    assert g.action[0] == pytest.approx(0.01 / S)   # only the 1 cm left
    assert g.action[1] == 0.4 and g.kinds == (WORKSPACE,)
    assert eef[0] + g.action[0] * S <= edge_x + 1e-12


def test_an_end_effector_already_outside_may_move_back_but_not_further_out():
    eef = (ARM.workspace.high[0] + 0.05, 0.0, 1.1)
    assert run(act(0.5), eef=eef, last=act(0.5)).action[0] == 0.0
    back = run(act(-0.5), eef=eef, last=act(-0.5))
    assert back.action[0] == -0.5 and back.kinds == ()


def test_descending_below_the_table_plus_margin_is_stopped_at_the_floor():
    floor = ARM.table_height_m + ARM.table_margin_m
    eef = (0.0, 0.0, floor + 0.02)
    g = run(act(dz=-1.0), eef=eef, last=act(dz=-1.0))
    assert eef[2] + g.action[2] * S == pytest.approx(floor)
    assert g.kinds == (TABLE_HEIGHT,)


def test_the_table_margin_still_lets_a_lift_grasp_reach_the_cube_centre():
    cube_centre_z = ARM.table_height_m + 0.02   # Lift's cube: 2 cm half size on the table top
    assert ARM.table_margin_m < cube_centre_z - ARM.table_height_m
    assert 0.005 <= ARM.table_margin_m <= 0.01


def test_a_table_contact_stops_and_backs_off_upward_for_a_few_steps():
    g = run(act(0.5, 0.5, -1.0, 1.0), contact=True, last=act(0.5, 0.5, -1.0, 1.0))
    assert g.action == act(dz=ARM.backoff_dz) and g.kinds == (TABLE_CONTACT,)
    steps, st = 1, g.state
    while st.backoff_left > 0:    # the back-off goes on without contact, whatever the brain says
        g = guard(GuardInput(act(dz=-1.0), MID, False), st, LIM)
        assert g.action == act(dz=ARM.backoff_dz) and g.kinds == (TABLE_CONTACT,)
        steps, st = steps + 1, g.state
    assert steps == ARM.backoff_steps
    after = guard(GuardInput(act(dz=-0.2), MID, False), st, LIM)   # the brain's again, from the back-off's pace
    assert TABLE_CONTACT not in after.kinds
    assert after.action[2] == pytest.approx(max(-0.2, ARM.backoff_dz - LIM.rate_cap[2]))


def test_a_spec_without_position_dimensions_is_refused():
    with pytest.raises(ValueError, match="dz"):
        arm_limits(("dx", "dy", "gripper"), (-1.0,) * 3, (1.0,) * 3)


def quat_tilted_about_x(t: float) -> tuple[float, float, float, float]:
    """Pointing straight down (180 degrees about x), then tilted by t about world x: (x, y, z, w)."""
    a = math.pi + t
    return (math.sin(a / 2), 0.0, 0.0, math.cos(a / 2))


def rot(dax: float = 0.0, day: float = 0.0, daz: float = 0.0, dz: float = 0.0) -> tuple[float, ...]:
    return (0.0, 0.0, dz, dax, day, daz, 0.0)


def run_q(proposal, t: float, eef=MID):
    return guard(GuardInput(proposal, eef, False, quat_tilted_about_x(t)), GuardState(proposal), LIM)


def test_a_roll_past_the_tilt_limit_is_removed_but_yaw_kept():
    near_limit = ARM.max_tilt_rad - 0.05
    g = run_q(rot(dax=0.4, daz=0.3), near_limit)
    assert g.action == rot(daz=0.3) and g.kinds == (WORKSPACE,)
    assert run_q(rot(dax=-0.4), near_limit).action == rot(dax=-0.4)   # back toward upright: fine
    assert run_q(rot(dax=0.1), 0.1).action == rot(dax=0.1)             # small tilts high up: fine


def test_close_to_the_table_the_hand_may_not_tilt_into_it():
    low = (0.0, 0.0, ARM.table_height_m + ARM.table_margin_m + 0.012)
    g = run_q(rot(dax=0.4), 0.2, eef=low)       # well within the limit, but the hand would meet the table
    assert g.action == rot() and g.kinds == (WORKSPACE,)


def quat_tilted_about_y(t: float) -> tuple[float, float, float, float]:
    """Pointing straight down, then tilted by t about world y: the hand's long axis (eef x) dips."""
    return (math.cos(t / 2), 0.0, -math.sin(t / 2), 0.0)


def drop(axis_z: tuple[float, float, float]) -> float:
    """How far the hand box reaches below the grip site, given the world z of the eef frame's axes."""
    box = ARM.hand_box
    return -sum(min(lo * a, hi * a) for lo, hi, a in zip(box.low, box.high, axis_z, strict=True))


def test_a_tilted_hand_keeps_the_grip_site_higher_above_the_table():
    floor = ARM.table_height_m + ARM.table_margin_m
    t = 0.5
    # Tilted about x, the hand's short side dips: its axes' world z are (0, -sin t, -cos t).
    rise = drop((0.0, -math.sin(t), -math.cos(t))) + ARM.hand_clearance_m
    eef = (0.0, 0.0, floor + rise + 0.02)
    g = run_q(rot(dz=-1.0), t, eef=eef)
    assert eef[2] + g.action[2] * S == pytest.approx(floor + rise)
    assert g.kinds == (TABLE_HEIGHT,)
    upright = run_q(rot(dz=-0.2), 0.0, eef=(0.0, 0.0, floor + 0.02))   # upright: the plain floor
    assert upright.action[2] == pytest.approx(-0.2)


def test_the_hand_s_long_side_dipping_keeps_it_higher_than_its_short_side():
    floor = ARM.table_height_m + ARM.table_margin_m
    t = 0.5
    q_long = quat_tilted_about_y(t)
    long_rise = drop((-math.sin(t), 0.0, -math.cos(t))) + ARM.hand_clearance_m
    eef = (0.0, 0.0, floor + long_rise + 0.02)
    short = run_q(rot(dz=-1.0), t, eef=eef)
    long = guard(GuardInput(rot(dz=-1.0), eef, False, q_long), GuardState(rot(dz=-1.0)), LIM)
    # The same tilt, the same height: the short side may go lower; the long side is stopped at its floor.
    assert eef[2] + long.action[2] * S == pytest.approx(floor + long_rise)
    assert short.action[2] < long.action[2]


def test_a_pose_that_would_put_the_hand_on_the_table_is_refused():
    # 3 cm above the floor, tilted 0.15 rad along its long side: tilting on to 0.4 rad would put the
    # hand's corner 1 cm into the table (with its clearance), going down 2.5 cm 1.4 cm.
    floor = ARM.table_height_m + ARM.table_margin_m
    eef = (0.0, 0.0, floor + 0.03)
    g = guard(GuardInput(rot(day=-0.5, dz=-0.5), eef, False, quat_tilted_about_y(0.15)), GuardState(ZERO), LIM)
    rise = drop((-math.sin(0.15), 0.0, -math.cos(0.15))) + ARM.hand_clearance_m
    assert g.action[4] == 0.0
    assert eef[2] + g.action[2] * S == pytest.approx(floor + rise)
    assert WORKSPACE in g.kinds and TABLE_HEIGHT in g.kinds


def test_a_hand_sagged_below_its_floor_is_lifted_back_and_not_moved_sideways():
    floor = ARM.table_height_m + ARM.table_margin_m
    t = 0.7      # past the tilt limit: the OSC let it drift there, driven into its reach
    rise = drop((-math.sin(t), 0.0, -math.cos(t))) + ARM.hand_clearance_m
    eef = (0.2, -0.3, floor + rise - 0.02)
    push = (1.0, -1.0, 0.0, 0.0, 0.0, 0.0, 1.0)
    g = guard(GuardInput(push, eef, False, quat_tilted_about_y(t)), GuardState(push), LIM)
    assert g.action[:2] == (0.0, 0.0) and g.action[2] > 0.0 and g.action[6] == 1.0
    assert g.kinds == (TABLE_HEIGHT,)


def test_near_a_wall_the_gripper_does_not_roll_or_pitch_but_may_yaw():
    near_wall = (ARM.workspace.high[0] - ARM.workspace_margin_m - 0.03, 0.0, 1.1)
    g = run_q(rot(dax=0.3, day=-0.2, daz=0.4), 0.1, eef=near_wall)
    assert g.action == rot(daz=0.4) and g.kinds == (WORKSPACE,)
    assert run_q(rot(dax=0.3, day=-0.2), 0.1).action == rot(dax=0.3, day=-0.2)   # in the open: allowed


def test_an_upright_hand_at_the_floor_still_moves_sideways():
    """The lift is for a tilted hand reaching below the grip site; upright, the fingers hold the floor."""
    floor = ARM.table_height_m + ARM.table_margin_m
    g = run_q((0.3, -0.3, 0.0, 0.0, 0.0, 0.0, 0.0), 0.0, eef=(0.0, 0.0, floor - 0.002))
    assert g.action[:3] == (0.3, -0.3, 0.0) and g.kinds == ()


def test_a_tilted_hand_held_at_its_floor_still_moves_sideways():
    floor = ARM.table_height_m + ARM.table_margin_m
    t = 0.7
    rise = drop((-math.sin(t), 0.0, -math.cos(t))) + ARM.hand_clearance_m
    g = guard(GuardInput((0.3, -0.3, 0.0, 0.0, 0.0, 0.0, 0.0), (0.0, 0.0, floor + rise - 0.002), False,
                         quat_tilted_about_y(t)), GuardState(ZERO), LIM)
    assert g.action[:2] == (0.3, -0.3) and g.action[2] >= 0.0
