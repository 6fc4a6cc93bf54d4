"""Planning: occupancy grid, A* shortest path lengths on known arenas, and the start/goal edge cases."""

from __future__ import annotations

import math

import pytest

from cerebra.cli.planning import build_grid, plan_path, shortest_path_length
from cerebra.common.robot import MOBILE_BASE
from cerebra.testsupport.arena import make_arena, make_box, make_cylinder

R = MOBILE_BASE.robot_radius


def test_empty_arena_shortest_path_is_straight_to_the_reach_circle() -> None:
    arena = make_arena(2.0, 1.5, start=(-1.0, 0.0, 0.0), target=(1.0, 0.0))
    # 2 m centre to centre, minus cylinder radius 0.10 and reach 0.55.
    assert shortest_path_length(arena) == pytest.approx(1.35, abs=0.03)


def test_start_already_within_reach_has_zero_length() -> None:
    arena = make_arena(2.0, 1.5, start=(0.5, 0.0, 0.0), target=(1.0, 0.0))
    assert shortest_path_length(arena) == 0.0


def _geodesic_around_wall() -> float:
    """Exact shortest path for a disc of radius R from (-1, 0) around the wall's top end to the reach
    circle (radius 0.65) of a target at (1, 0): tangent, arc, 0.1 m top, arc, tangent (symmetric)."""
    ax, ay = -0.05, 0.8  # rounded corner centre of the inflated wall
    d = math.hypot(ax + 1.0, ay)
    tangent = math.sqrt(d * d - R * R)
    to_start = math.atan2(-ay, -1.0 - ax) % (2 * math.pi)
    t1 = to_start - math.acos(R / d)
    arc = (t1 - math.pi / 2) * R
    return 2 * tangent + 2 * arc + 0.1 - 0.65


def test_spl_reference_is_close_to_the_exact_geodesic_around_a_wall() -> None:
    wall = make_box("inner", 0.0, 0.0, 0.05, 0.8)
    arena = make_arena(2.0, 1.6, start=(-1.0, 0.0, 0.0), target=(1.0, 0.0), inner_walls=[wall])
    exact = _geodesic_around_wall()
    assert exact == pytest.approx(2.347, abs=0.002)
    assert shortest_path_length(arena) == pytest.approx(exact, rel=0.01)


def test_plan_waypoints_stay_in_free_space() -> None:
    wall = make_box("inner", 0.0, 0.0, 0.05, 0.8)
    arena = make_arena(2.0, 1.6, start=(-1.0, 0.0, 0.0), target=(1.0, 0.0), inner_walls=[wall])
    plan = plan_path(arena)
    assert plan.ok and plan.grid is not None
    assert plan.length >= _geodesic_around_wall()  # full inflation: never shorter than exact
    for a, b in zip(plan.waypoints, plan.waypoints[1:], strict=False):
        assert plan.grid.line_free(a, b)


def test_blocked_target_is_unreachable() -> None:
    # A wall across the whole arena: no path.
    wall = make_box("divider", 0.0, 0.0, 0.05, 1.6)
    arena = make_arena(2.0, 1.5, start=(-1.0, 0.0, 0.0), target=(1.0, 0.0), inner_walls=[wall])
    plan = plan_path(arena)
    assert not plan.ok and math.isinf(plan.length)


def test_gap_narrower_than_the_robot_is_not_passable() -> None:
    # Two wall halves leave a 0.4 m gap (< 2R = 0.514 m): must go around through the wide side gap.
    walls = [make_box("upper", 0.0, 0.85, 0.05, 0.65), make_box("lower", 0.0, -0.85, 0.05, 0.65)]
    arena = make_arena(2.0, 1.5, start=(-1.0, 0.0, 0.0), target=(1.0, 0.0), inner_walls=walls)
    assert not plan_path(arena).ok
    walls_wide = [make_box("upper", 0.0, 0.95, 0.05, 0.55), make_box("lower", 0.0, -0.95, 0.05, 0.55)]
    arena = make_arena(2.0, 1.5, start=(-1.0, 0.0, 0.0), target=(1.0, 0.0), inner_walls=walls_wide)
    assert plan_path(arena).length == pytest.approx(1.35, abs=0.05)  # 0.8 m gap: straight through


def test_grid_inflation_and_moving_obstacles_override() -> None:
    arena = make_arena(2.0, 1.5, start=(-1.0, 0.0, 0.0), target=(1.5, 1.0),
                       obstacles=[make_cylinder("obstacle_0", 0.0, 0.0, 0.2)])
    grid = build_grid(arena)
    assert not grid.free_at(0.0, 0.0)
    assert not grid.free_at(0.0, 0.2 + R - 0.03)
    assert grid.free_at(0.0, 0.2 + R + 0.06)
    assert not grid.free_at(-1.95, 0.0)  # too close to the west wall for the robot's disc
    moved = build_grid(arena, obstacles=[make_cylinder("obstacle_0", 1.0, -1.0, 0.2)])
    assert moved.free_at(0.0, 0.0) and not moved.free_at(1.0, -1.0)
