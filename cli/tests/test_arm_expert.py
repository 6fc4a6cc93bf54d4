"""The scripted Lift expert as a pure function (cerebra.cli.arm_expert): phases and action bounds."""

from __future__ import annotations

from cerebra.cli.arm_expert import (
    ABOVE_M,
    CAN_GRASP_DZ_M,
    CARRY_ABOVE_M,
    CLOSE_STEPS,
    DROP_ABOVE_M,
    GRASP_DEPTH_M,
    LIFT_M,
    OPEN_STEPS,
    STACK_DZ_M,
    Phase,
    lift_action,
    pick_place_can_action,
    stack_action,
)

CUBE = (0.02, -0.01, 0.83)


def test_far_above_moves_toward_the_hover_point_with_the_gripper_open() -> None:
    values, phase = lift_action((-0.10, 0.02, 1.02), CUBE, Phase())
    assert len(values) == 7 and all(-1.0 <= v <= 1.0 for v in values)
    assert values[0] > 0 and values[1] < 0 and values[2] < 0  # toward the cube, down
    assert values[3:6] == [0.0, 0.0, 0.0] and values[6] == -1.0
    assert phase.name == "above" and phase.steps == 1


def test_at_the_hover_point_it_descends_then_closes_then_lifts() -> None:
    hover = (CUBE[0], CUBE[1], CUBE[2] + ABOVE_M)
    values, phase = lift_action(hover, CUBE, Phase())
    assert phase.name == "descend" and values[2] == -1.0 and values[6] == -1.0
    grasp = (CUBE[0], CUBE[1], CUBE[2] + GRASP_DEPTH_M)   # a little above the centre: the fingertips clear the table
    values, phase = lift_action(CUBE, CUBE, phase)
    assert phase.name == "descend" and values[2] > 0.0       # too low: back up to the grasp height
    values, phase = lift_action(grasp, CUBE, phase)
    assert phase.name == "close" and values[:6] == [0.0] * 6 and values[6] == 1.0
    for _ in range(CLOSE_STEPS - 1):
        values, phase = lift_action(grasp, CUBE, phase)
        assert phase.name == "close"
    values, phase = lift_action(grasp, CUBE, phase)
    assert phase.name == "lift" and phase.lift_z == grasp[2] + LIFT_M
    assert values[2] == 1.0 and values[6] == 1.0  # up, still gripping


def test_small_errors_give_proportional_not_saturated_actions() -> None:
    hover = (CUBE[0], CUBE[1], CUBE[2] + ABOVE_M)
    values, phase = lift_action((hover[0] - 0.02, hover[1], hover[2]), CUBE, Phase())
    assert phase.name == "above" and 0.0 < values[0] < 1.0


def test_the_lift_phase_holds_at_its_height() -> None:
    values, _ = lift_action((0.0, 0.0, 1.05), CUBE, Phase("lift", lift_z=1.05))
    assert values[:3] == [0.0, 0.0, 0.0] and values[6] == 1.0


CUBE_B = (-0.05, 0.08, 0.825)


def test_stack_carries_cube_a_over_cube_b_lowers_and_lets_go() -> None:
    held = (CUBE[0], CUBE[1], CUBE[2])
    phase = Phase("close", steps=CLOSE_STEPS)
    values, phase = stack_action(held, CUBE, CUBE_B, phase)  # grasp done: raise
    assert phase.name == "raise" and values[2] > 0 and values[6] == 1.0
    carry = (CUBE[0], CUBE[1], CUBE_B[2] + CARRY_ABOVE_M)
    values, phase = stack_action(carry, carry, CUBE_B, phase)
    assert phase.name == "carry" and values[0] < 0 and values[1] > 0 and values[6] == 1.0
    over = (CUBE_B[0], CUBE_B[1], carry[2])
    values, phase = stack_action(over, over, CUBE_B, phase)
    assert phase.name == "lower" and values[2] < 0 and values[6] == 1.0
    on = (CUBE_B[0], CUBE_B[1], CUBE_B[2] + STACK_DZ_M)
    values, phase = stack_action(on, on, CUBE_B, phase)
    assert phase.name == "release" and values[:6] == [0.0] * 6 and values[6] == -1.0
    for _ in range(OPEN_STEPS):
        values, phase = stack_action(on, on, CUBE_B, phase)
    assert phase.name == "retreat" and values[2] > 0 and values[6] == -1.0


def test_pick_place_can_grips_above_the_centre_and_releases_over_its_quadrant() -> None:
    can, target = (0.05, -0.28, 0.86), (0.1975, 0.4025, 0.86)
    hover = (can[0], can[1], can[2] + ABOVE_M)
    _, phase = pick_place_can_action(hover, can, target, Phase())
    assert phase.name == "descend"
    at_centre = (can[0], can[1], can[2])  # too low for the can: the fingers would meet the bin floor
    values, phase = pick_place_can_action(at_centre, can, target, phase)
    assert phase.name == "descend" and values[2] > 0
    grip = (can[0], can[1], can[2] + CAN_GRASP_DZ_M)
    _, phase = pick_place_can_action(grip, can, target, phase)
    assert phase.name == "close"
    release = (target[0], target[1], target[2] + DROP_ABOVE_M)
    _, phase = pick_place_can_action(release, release, target, Phase("lower"))
    assert phase.name == "release"


def test_the_can_expert_turns_a_tilted_hand_back_upright_within_its_bound():
    """Tilted, the hand reaches further out and down (next to a bin wall the safety layer would stop the
    grip above the can): the can expert turns it back toward straight down, a bounded step at a time."""
    import math

    import pytest

    from cerebra.cli.arm_expert import UPRIGHT_TURN, upright_turn
    from cerebra.common.arm import ARM
    from cerebra.common.armgeometry import frame, tilt, turned

    upright_q = (1.0, 0.0, 0.0, 0.0)   # half a turn about x: robosuite's hand pointing down
    tilted_q = (math.cos(0.1), 0.0, math.sin(0.1), 0.0)   # half a turn about an axis 0.1 rad off x: 0.2 rad tilt
    f = frame(tilted_q)
    assert tilt(f) > 0.1
    rx, ry = upright_turn(tilted_q)
    assert max(abs(rx), abs(ry)) <= UPRIGHT_TURN and (rx, ry) != (0.0, 0.0)
    s = ARM.osc_rot_scale_rad
    assert tilt(turned(f, rx * s, ry * s, 0.0)) < tilt(f) - 0.05
    assert upright_turn(upright_q) == pytest.approx([0.0, 0.0], abs=1e-9)
    assert upright_turn(None) == [0.0, 0.0]
    at_centre = (0.0, 0.0, 0.9)
    values, _ = pick_place_can_action(at_centre, (0.0, 0.0, 0.86), (0.2, 0.4, 0.86), Phase(), tilted_q)
    assert values[3:5] == [rx, ry] and values[5] == 0.0
    # carrying to the far bin it does not (there the arm cannot stay upright and would stall)
    values, _ = pick_place_can_action((0.1, 0.0, 1.08), (0.1, 0.0, 1.05), (0.2, 0.4, 0.86), Phase("carry"), tilted_q)
    assert values[3:6] == [0.0, 0.0, 0.0]


def test_the_can_expert_turns_its_fingers_off_a_bin_wall_it_would_grip_over():
    """Next to a bin wall a finger over the wall stops the grip above the can: the expert turns the hand
    (yaw) until the grip can reach its height, and does not turn where it already can."""
    from cerebra.cli.arm_expert import CAN_GRASP_DZ_M, grasp_turn, grip_floor
    from cerebra.common.arm import Box
    from cerebra.common.armgeometry import UPRIGHT

    floor = Box((-0.1, -0.5, 0.78), (0.3, 0.0, 0.82), "floor")
    wall = Box((-0.11, -0.01, 0.80), (0.31, 0.01, 0.90), "wall")   # a wall along x at y = 0
    supports = (floor, wall)
    free = (0.1, -0.25, 0.86)
    assert grip_floor(free, UPRIGHT, supports) <= free[2] + CAN_GRASP_DZ_M
    assert grasp_turn(free, UPRIGHT, supports) == 0.0
    near = (0.1, -0.085, 0.86)   # the fingers open along y: one would sit over the wall
    assert grip_floor(near, UPRIGHT, supports) > near[2] + CAN_GRASP_DZ_M
    assert grasp_turn(near, UPRIGHT, supports) != 0.0
