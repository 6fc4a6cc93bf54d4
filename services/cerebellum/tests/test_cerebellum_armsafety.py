"""The arm's hard safety layer (armsafety.py), without processes: what reaches the arm for a proposal.

Scenes here are made up (a table, a bin with walls) so that no scenario's numbers are assumed; the
property tests drive the layer on a kinematic model of the arm (the OSC reaches its goal each step)
with random scenes, starts and action sequences.
"""

from __future__ import annotations

import math

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cerebra.cerebellum.armsafety import (
    CLIPPED,
    NONFINITE,
    ORIENTATION,
    RATE_LIMIT,
    RECOVER,
    TABLE_CONTACT,
    TABLE_HEIGHT,
    WATCHDOG,
    WORKSPACE,
    ArmLimits,
    GuardInput,
    GuardState,
    SceneError,
    arm_limits,
    clear_of_supports,
    guard,
    inside_box,
    within_reach,
)
from cerebra.common.arm import ARM, Box, Scene
from cerebra.common.armgeometry import frame, tilt, wrap, yaw

TABLE = Box((-0.4, -0.4, 0.70), (0.4, 0.4, 0.75), "table")
SCENE = Scene((TABLE,), Box((-0.4, -0.4, 0.75), (0.4, 0.4, 1.35), "workspace"), (-0.56, 0.0, 0.86))
LIM = arm_limits(ARM.action_names, ARM.action_low, ARM.action_high, SCENE)
ZERO = (0.0,) * 7
UP = (1.0, 0.0, 0.0, 0.0)         # robosuite (x, y, z, w): 180 degrees about x, the gripper pointing down
MID = (0.0, 0.0, 1.05)            # well inside, 30 cm above the table
S = ARM.osc_pos_scale_m


def act(dx: float = 0.0, dy: float = 0.0, dz: float = 0.0, grip: float = 0.0) -> tuple[float, ...]:
    return (dx, dy, dz, 0.0, 0.0, 0.0, grip)


def rot(dax: float = 0.0, day: float = 0.0, daz: float = 0.0) -> tuple[float, ...]:
    return (0.0, 0.0, 0.0, dax, day, daz, 0.0)


def run(proposal, eef=MID, q=UP, contact=False, last=ZERO, backoff=0, lim=LIM, yaw_ref=None):
    return guard(GuardInput(proposal, eef, contact, q), GuardState(last, backoff, yaw_ref), lim)


def quat_mul(a, b):
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz)


def turn(q, rx: float, ry: float, rz: float):
    """q turned by a world-frame axis-angle (the OSC's rotation goal)."""
    angle = math.sqrt(rx * rx + ry * ry + rz * rz)
    if angle < 1e-12:
        return q
    s = math.sin(angle / 2) / angle
    return quat_mul((rx * s, ry * s, rz * s, math.cos(angle / 2)), q)


def tilted(t: float, about: str = "x"):
    return turn(UP, t if about == "x" else 0.0, t if about == "y" else 0.0, 0.0)


def step(eef, q, a, lim: ArmLimits = LIM):
    """The kinematic arm: the OSC goal is reached."""
    s, r = lim.osc_scale_m, lim.osc_rot_scale_rad
    return (eef[0] + a[0] * s, eef[1] + a[1] * s, eef[2] + a[2] * s), turn(q, a[3] * r, a[4] * r, a[5] * r)


# ---- the filters before the invariants -------------------------------------------------------------
def test_a_gentle_brain_action_passes_unchanged():
    g = run(act(0.2, -0.1, 0.3, -1.0))
    assert g.action == act(0.2, -0.1, 0.3, -1.0) and g.kinds == ()


def test_nan_inf_or_a_wrong_length_sends_the_zero_action():
    for bad in (act(0.1, 0.0, 0.0, math.nan), act(math.inf), act(-math.inf), (0.1, 0.2)):
        g = run(bad)
        assert g.action == ZERO and g.kinds == (NONFINITE,)


def test_no_fresh_action_or_no_state_to_check_it_holds_the_pose():
    assert run(None).action == ZERO and run(None).kinds == (WATCHDOG,)
    for eef, q in ((None, UP), (MID, None), ((math.nan, 0.0, 1.0), UP)):
        g = run(act(0.2), eef=eef, q=q)
        assert g.action == ZERO and g.kinds == (WATCHDOG,)


def test_out_of_bounds_values_are_clipped_and_jumps_spread_at_the_rate_cap():
    g = run(act(0.3, 0.0, 0.0, 5.0), last=act(0.3, 0.0, 0.0, 1.0))
    assert g.action == act(0.3, 0.0, 0.0, 1.0) and g.kinds == (CLIPPED,)
    cap = LIM.rate_cap[0]
    g = run(act(1.0, -1.0))
    assert g.action[:2] == (cap, -cap) and g.kinds == (RATE_LIMIT,)
    g = run(act(grip=ARM.gripper_close), last=act(grip=ARM.gripper_open))   # the gripper acts by sign
    assert g.action[6] == ARM.gripper_close and g.kinds == ()


# ---- workspace, reach, supports ------------------------------------------------------------------
def test_motion_out_of_the_workspace_is_removed_but_motion_along_it_kept():
    eef = (0.0, LIM.box_high[1] - 0.01, 1.05)
    g = run(act(0.4, 0.5), eef=eef, last=act(0.4, 0.5))
    assert g.action[1] == pytest.approx(0.01 / S) and g.action[0] == pytest.approx(0.4)
    assert g.kinds == (WORKSPACE,)


def test_an_end_effector_outside_is_brought_back_at_the_recover_rate_whatever_the_brain_says():
    eef = (LIM.box_high[0] + 0.05, 0.0, 1.05)
    for proposal in (act(0.5), act(-1.0), None, act(math.nan)):
        g = run(proposal, eef=eef, last=act(0.5))
        assert -LIM.recover_rate <= g.action[0] < 0.0 and RECOVER in g.kinds


def test_descending_stops_where_the_fingertips_keep_their_margin_above_the_table():
    g = run(act(dz=-1.0), eef=(0.0, 0.0, 0.80), last=act(dz=-1.0))
    z = 0.80 + g.action[2] * S
    lowest_tip = max(b.high[2] for b in ARM.finger_boxes)   # the grip site's z points down when upright
    assert z - lowest_tip == pytest.approx(TABLE.high[2] + ARM.support_margin_m, abs=1e-9)
    assert TABLE_HEIGHT in g.kinds


BIN = Scene((Box((-0.2, -0.3, 0.78), (0.2, 0.3, 0.80), "bin_floor"), Box((0.2, -0.3, 0.80), (0.22, 0.3, 0.90), "bin_wall")),
            Box((-0.2, -0.3, 0.80), (0.22, 0.3, 1.40), "workspace"), (-0.56, 0.0, 0.86))
BIN_LIM = arm_limits(ARM.action_names, ARM.action_low, ARM.action_high, BIN)


def test_the_hand_does_not_sweep_into_a_bin_wall_but_may_lift_over_it():
    low_in_bin = (0.0, 0.0, 0.84)
    g = run(act(dx=1.0), eef=low_in_bin, last=act(dx=1.0), lim=BIN_LIM)
    nxt, _ = step(low_in_bin, UP, g.action, BIN_LIM)
    assert clear_of_supports(low_in_bin, nxt, frame(UP), frame(UP), BIN_LIM)
    assert nxt[0] + ARM.hand_box.high[0] + BIN_LIM.support_side_margin_m < 0.2 + 1e-9   # stops short of it
    lifted = run(act(dx=1.0, dz=1.0), eef=low_in_bin, last=act(dx=1.0, dz=1.0), lim=BIN_LIM)
    assert lifted.action[2] > 0.0


def test_a_hand_tilted_into_the_table_is_lifted_and_not_moved_sideways():
    tilted_low = (0.0, 0.0, 0.77)   # upright this would be fine; rolled 0.5 rad the hand's long end (y) is in the table
    g = run(act(0.5, 0.5, -1.0), eef=tilted_low, q=tilted(0.5, "x"), last=act(0.5, 0.5, -1.0))
    assert g.action[0] == 0.0 and g.action[1] == 0.0 and g.action[2] > 0.0 and RECOVER in g.kinds


def test_when_invariants_conflict_support_clearance_comes_first_then_the_workspace():
    # Outside the box along +y and with the fingers in the table: lift first, no sideways motion yet.
    low_and_out = (0.0, LIM.box_high[1] + 0.03, TABLE.high[2] + 0.005)
    g = run(act(0.0, 1.0, -1.0), eef=low_and_out, last=act(0.0, 1.0, -1.0))
    assert g.action[2] > 0.0 and g.action[0] == 0.0 and g.action[1] == 0.0 and RECOVER in g.kinds
    # Clear of the table but still out: back into the box, whatever the brain asks.
    out_high = (0.0, LIM.box_high[1] + 0.03, 1.05)
    g = run(act(0.0, 1.0, 0.0), eef=out_high, last=act(0.0, 1.0, 0.0))
    assert g.action[1] < 0.0 and RECOVER in g.kinds
    # Out of the box and tilted past the limit: both come back in the same tick.
    g = run(act(0.0, 1.0, 0.0), eef=out_high, q=tilted(ARM.max_tilt_rad + 0.2), last=act(0.0, 1.0, 0.0))
    assert g.action[1] < 0.0 and (g.action[3] != 0.0 or g.action[4] != 0.0)


# ---- orientation -----------------------------------------------------------------------------------
def test_a_roll_past_the_tilt_limit_is_removed_but_a_small_yaw_kept():
    g = run(rot(dax=0.25, daz=0.1), q=tilted(ARM.max_tilt_rad - 0.05), last=rot(dax=0.25, daz=0.1))
    assert g.action[3] == 0.0 and g.action[4] == 0.0 and g.action[5] == pytest.approx(0.1)
    assert ORIENTATION in g.kinds


def test_tilt_drift_the_brain_did_not_command_is_corrected():
    q = tilted(ARM.max_tilt_rad + 0.2)
    for _ in range(20):
        g = run(act(dx=0.2), q=q, last=act(dx=0.2))
        if RECOVER not in g.kinds:
            break
        _, q = step(MID, q, g.action)
    assert tilt(frame(q)) <= ARM.max_tilt_rad + 1e-9 and RECOVER not in g.kinds


def test_yaw_is_kept_within_its_range_of_the_first_yaw_and_a_turn_beyond_is_undone():
    ref = yaw(frame(UP))
    q = UP
    for _ in range(40):
        g = run(rot(daz=1.0), q=q, last=rot(daz=1.0), yaw_ref=ref)
        _, q = step(MID, q, g.action)
    assert abs(wrap(yaw(frame(q)) - ref)) <= ARM.max_yaw_rad + 1e-6
    beyond = turn(UP, 0.0, 0.0, ARM.max_yaw_rad + 0.3)
    g = run(rot(daz=1.0), q=beyond, last=rot(daz=1.0), yaw_ref=ref)
    assert g.action[5] < 0.0 and RECOVER in g.kinds


def test_fast_turns_are_capped():
    g = run(rot(0.5, 0.5, 0.5), last=rot(0.5, 0.5, 0.5))
    assert math.dist(g.action[3:6], (0.0, 0.0, 0.0)) == pytest.approx(ARM.max_turn)
    assert ORIENTATION in g.kinds


# ---- contact and scenes ------------------------------------------------------------------------------
def test_a_table_contact_stops_and_backs_off_upward_for_a_few_steps():
    g = run(act(0.5, 0.5, -1.0, 1.0), contact=True, last=act(0.5, 0.5, -1.0, 1.0))
    assert g.action == act(dz=ARM.backoff_dz) and g.kinds == (TABLE_CONTACT,)
    steps, state = 1, g.state
    while state.backoff_left > 0:
        g = guard(GuardInput(act(dz=-1.0), MID, False, UP), state, LIM)
        assert g.action == act(dz=ARM.backoff_dz) and g.kinds == (TABLE_CONTACT,)
        steps, state = steps + 1, g.state
    assert steps == ARM.backoff_steps


def test_a_spec_without_position_dimensions_is_refused():
    with pytest.raises(ValueError, match="dz"):
        arm_limits(("dx", "dy", "gripper"), (-1.0,) * 3, (1.0,) * 3, SCENE)


def test_a_scene_the_layer_cannot_guard_is_refused_naming_it():
    ws = SCENE.workspace
    with pytest.raises(SceneError, match="no supports"):
        arm_limits(ARM.action_names, ARM.action_low, ARM.action_high, Scene((), ws, SCENE.robot_base))
    bad = Box((0.0, 0.0, math.nan), (0.1, 0.1, 0.8), "bin_wall_3")
    with pytest.raises(SceneError, match="bin_wall_3"):
        arm_limits(ARM.action_names, ARM.action_low, ARM.action_high, Scene((TABLE, bad), ws, SCENE.robot_base))
    tower = Box((0.0, 0.0, 0.75), (0.1, 0.1, 1.5), "shelf")
    with pytest.raises(SceneError, match="shelf"):
        arm_limits(ARM.action_names, ARM.action_low, ARM.action_high, Scene((TABLE, tower), ws, SCENE.robot_base))


# ---- properties on a kinematic arm ---------------------------------------------------------------
def invariants_hold(eef, q, lim: ArmLimits, yaw_ref: float) -> bool:
    f = frame(q)
    return (inside_box(eef, lim) and within_reach(eef, lim) and clear_of_supports(eef, eef, f, f, lim)
            and tilt(f) <= lim.max_tilt_rad + 1e-6 and abs(wrap(yaw(f) - yaw_ref)) <= lim.max_yaw_rad + 1e-6)


@st.composite
def scenes(draw):
    """A table at a random height and size, sometimes a bin with a wall on it, the base behind it."""
    top = draw(st.floats(0.6, 0.95))
    hx, hy = draw(st.floats(0.3, 0.5)), draw(st.floats(0.3, 0.55))
    cx = draw(st.floats(-0.05, 0.1))
    supports = [Box((cx - hx, -hy, top - 0.05), (cx + hx, hy, top), "table")]
    if draw(st.booleans()):
        wx, wh = draw(st.floats(cx - 0.2, cx + 0.2)), draw(st.floats(0.03, 0.12))
        supports.append(Box((wx, -0.3, top), (wx + 0.02, 0.3, top + wh), "wall"))
    ws = Box((cx - hx, -hy, top), (cx + hx, hy, top + 0.6), "workspace")
    return Scene(tuple(supports), ws, (cx - hx - 0.16, draw(st.floats(-0.1, 0.1)), top + 0.11))


def start_inside(draw, lim: ArmLimits):
    f_up = frame(UP)
    for _ in range(50):
        p = tuple(draw(st.floats(lo, hi)) for lo, hi in zip(lim.box_low, lim.box_high, strict=True))
        if within_reach(p, lim) and clear_of_supports(p, p, f_up, f_up, lim):
            return p
    return None


action_vectors = st.lists(st.one_of(st.floats(-2.0, 2.0), st.floats(-1e6, 1e6), st.sampled_from((math.nan, math.inf))),
                          min_size=7, max_size=7)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data(), scene=scenes())
def test_no_predicted_state_leaves_the_invariants_whatever_the_brain_sends(data, scene):
    lim = arm_limits(ARM.action_names, ARM.action_low, ARM.action_high, scene)
    eef = start_inside(data.draw, lim)
    if eef is None:
        return
    q, state = UP, GuardState(lim.zero)
    ref = yaw(frame(UP))
    for _ in range(data.draw(st.integers(20, 80))):
        proposal = data.draw(st.one_of(st.none(), action_vectors.map(tuple)))
        g = guard(GuardInput(proposal, eef, False, q), state, lim)
        state = g.state
        eef, q = step(eef, q, g.action, lim)
        assert invariants_hold(eef, q, lim, ref), (eef, tilt(frame(q)), g.kinds)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data(), scene=scenes())
def test_a_violated_start_is_brought_back_within_a_bounded_number_of_ticks(data, scene):
    lim = arm_limits(ARM.action_names, ARM.action_low, ARM.action_high, scene)
    good = start_inside(data.draw, lim)
    if good is None:
        return
    off = tuple(data.draw(st.floats(-0.1, 0.1)) for _ in range(2)) + (data.draw(st.floats(0.0, 0.1)),)
    eef = (good[0] + off[0], good[1] + off[1], good[2] + off[2])
    q = tilted(data.draw(st.floats(0.0, 0.9)), data.draw(st.sampled_from("xy")))
    state = GuardState(lim.zero, 0, yaw(frame(UP)))
    ticks = 0
    while not invariants_hold(eef, q, lim, yaw(frame(UP))):
        proposal = data.draw(action_vectors.map(tuple))
        g = guard(GuardInput(proposal, eef, False, q), state, lim)
        state = g.state
        eef, q = step(eef, q, g.action, lim)
        ticks += 1
        assert ticks <= 60, (eef, tilt(frame(q)))
