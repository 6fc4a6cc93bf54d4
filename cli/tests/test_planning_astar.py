"""Planning: occupancy grid, A* shortest path lengths on known arenas, pure pursuit following."""

from __future__ import annotations

import math

import pytest

from cerebra.cli.planning import (
    PurePursuit,
    build_grid,
    make_arena,
    make_box,
    make_cylinder,
    plan_path,
    shortest_path_length,
)

R = 0.257  # robot radius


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


def _drive(arena, plan, steps: int = 600, dt: float = 0.1) -> tuple[float, float, float, float]:
    """Unicycle kinematics following the plan; returns final x, y and min clearance, path length."""
    x, y, yaw = arena.start.x, arena.start.y, arena.start.yaw
    pp = PurePursuit(plan.waypoints)
    grid = plan.grid
    min_clear = math.inf
    travelled = 0.0
    for _ in range(steps):
        v, w, done = pp.step(x, y, yaw)
        assert abs(v) <= 0.26 + 1e-9 and abs(w) <= 1.82 + 1e-9
        if done:
            break
        nx, ny = x + v * math.cos(yaw) * dt, y + v * math.sin(yaw) * dt
        travelled += math.hypot(nx - x, ny - y)
        x, y, yaw = nx, ny, yaw + w * dt
        r, c = grid.cell(x, y)
        min_clear = min(min_clear, float(grid.clearance[r, c]))
    return x, y, min_clear, travelled


def test_pure_pursuit_follows_the_plan_around_obstacles_to_the_goal() -> None:
    wall = make_box("inner", 0.0, 0.0, 0.05, 0.8)
    arena = make_arena(2.0, 1.6, start=(-1.0, 0.0, math.pi / 2), target=(1.0, 0.0), inner_walls=[wall])
    # An expert plans with a margin (pure pursuit cuts corners by a few cm) and stops inside
    # reach but outside the 0.40 m hard-avoid distance.
    plan = plan_path(arena, goal_radius=arena.target.radius + 0.45, inflation=R + 0.10)
    x, y, min_clear, travelled = _drive(arena, plan)
    target = (arena.target.x, arena.target.y)
    assert math.dist((x, y), target) - arena.target.radius <= 0.55
    assert min_clear >= R  # never touches the robot's disc
    assert travelled <= plan.length * 1.15


def test_pure_pursuit_turns_in_place_when_facing_away() -> None:
    pp = PurePursuit([(0.0, 0.0), (1.0, 0.0)])
    v, w, done = pp.step(0.0, 0.0, math.pi)
    assert v == 0.0 and abs(w) > 0.5 and not done
