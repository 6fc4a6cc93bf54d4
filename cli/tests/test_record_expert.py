"""The privileged expert on a kinematic diff-drive model: it reaches the target, stops inside the
reach distance but outside the hard-avoid distance, and never asks for more than the cerebellum allows."""

from __future__ import annotations

import math

import pytest

from cerebra.cli.expert import ACCEL_ANG, ACCEL_LIN, Expert, ExpertConfig
from cerebra.cli.planning import build_grid
from cerebra.common.robot import MOBILE_BASE
from cerebra.testsupport.arena import make_arena, make_box, make_cylinder

REACH = MOBILE_BASE.reach_m
MAX_LIN, MAX_ANG = MOBILE_BASE.max_lin, MOBILE_BASE.max_ang


def drive(arena, steps: int = 900, search_first: bool = False):
    """Unicycle integration at the control period; returns the trace of (x, y, yaw, v, w, dist)."""
    expert = Expert(arena, ExpertConfig(search_first=search_first))
    x, y, yaw = arena.start.x, arena.start.y, arena.start.yaw
    dt = arena.control_period_s
    trace = []
    for k in range(steps):
        dist = math.hypot(arena.target.x - x, arena.target.y - y) - arena.target.radius
        v, w = expert.act(x, y, yaw, dist, k * dt)
        trace.append((x, y, yaw, v, w, dist))
        if k > 10 and dist <= REACH and v == 0.0 and w == 0.0:
            break
        x += v * math.cos(yaw) * dt
        y += v * math.sin(yaw) * dt
        yaw += w * dt
    return trace


ARENAS = {
    "empty_behind": make_arena(2.0, 2.0, start=(-1.4, -1.4, 2.6), target=(1.3, 1.2)),
    "obstacles": make_arena(
        2.0, 2.0, start=(-1.5, 0.0, 0.0), target=(1.5, 0.1),
        obstacles=[make_box("obstacle_0", 0.0, 0.0, 0.3, 0.8), make_cylinder("obstacle_1", 0.9, -0.9, 0.25)]),
    "inner_wall": make_arena(
        2.5, 2.0, start=(-2.0, -1.5, 1.57), target=(-2.0, 1.5),
        inner_walls=[make_box("wall_inner_0", -1.2, 0.0, 1.3, 0.05)]),
}


@pytest.mark.parametrize("name", sorted(ARENAS))
def test_expert_reaches_target_within_limits(name: str) -> None:
    arena = ARENAS[name]
    trace = drive(arena)
    x, y, yaw, v, w, dist = trace[-1]
    assert v == 0.0 and w == 0.0, f"{name}: did not come to rest ({v}, {w})"
    assert MOBILE_BASE.hard_avoid_m < dist <= REACH, f"{name}: stopped {dist:.2f} m from the target's surface"
    bearing = math.atan2(arena.target.y - y, arena.target.x - x) - yaw
    assert abs((bearing + math.pi) % (2 * math.pi) - math.pi) < 0.2, "should end facing the target"
    dt = arena.control_period_s
    grid = build_grid(arena, include_target=False)
    for (x0, y0, _, v0, w0, _), (_, _, _, v1, w1, _) in zip(trace, trace[1:], strict=False):
        assert abs(v1) <= MAX_LIN + 1e-9 and abs(w1) <= MAX_ANG + 1e-9
        assert abs(v1 - v0) <= ACCEL_LIN * dt + 1e-9 and abs(w1 - w0) <= ACCEL_ANG * dt + 1e-9
        r, c = grid.cell(x0, y0)
        assert grid.clearance[r, c] > arena.robot_radius, f"{name}: robot disc touches a wall at ({x0:.2f}, {y0:.2f})"
    assert len(trace) * dt < 60.0


def test_expert_unreachable_target_stays_still() -> None:
    # the target is boxed in: no plan -> the expert does not wander into walls
    box = [make_box(f"wall_inner_{i}", bx, by, hx, hy) for i, (bx, by, hx, hy) in
           enumerate([(1.2, 0.7, 0.5, 0.05), (1.2, -0.7, 0.5, 0.05), (0.7, 0.0, 0.05, 0.75), (1.7, 0.0, 0.05, 0.75)])]
    arena = make_arena(2.0, 2.0, start=(-1.0, 0.0, 0.0), target=(1.2, 0.0), inner_walls=box)
    trace = drive(arena, steps=30)
    assert all(v == 0.0 for *_, v, _w, _d in trace)


def test_search_first_turns_left_until_the_target_is_in_view() -> None:
    # The target lies 1.8 rad to the right: the plain expert turns right, the searching one turns
    # left (as a camera-only brain searches) until the camera sees it, then drives there.
    arena = ARENAS["empty_behind"]
    assert drive(arena)[3][4] < 0
    trace = drive(arena, search_first=True)
    first_drive = next(k for k, (*_, v, _w, _d) in enumerate(trace) if v > 0)
    assert all(w >= 0 for *_, w, _d in trace[:first_drive])
    x, y, yaw = trace[first_drive][:3]
    bearing = math.atan2(arena.target.y - y, arena.target.x - x) - yaw
    assert abs((bearing + math.pi) % (2 * math.pi) - math.pi) < 0.6, "drives only once the target is in view"
    assert trace[-1][5] <= REACH and trace[-1][3] == 0.0


def test_search_first_drives_after_a_full_turn_without_a_sight_of_the_target() -> None:
    # Straight ahead but behind the inner wall: one full turn, then the path anyway (never spins forever).
    trace = drive(ARENAS["inner_wall"], search_first=True)
    assert trace[-1][5] <= REACH and trace[-1][3] == 0.0
    turned = sum(abs(w) for *_, v, w, _d in trace if v == 0.0) * ARENAS["inner_wall"].control_period_s
    assert turned >= 2 * math.pi


def test_label_ramps_from_the_measured_velocity_and_replans_off_the_path() -> None:
    # DAgger: another driver (a policy) put the robot 0.6 m off the expert's path, moving fast
    # away from the target; the label brakes from the measured speed and heads back, by a new plan.
    arena = ARENAS["obstacles"]
    expert = Expert(arena)
    x, y = arena.start.x, arena.start.y
    dist = math.hypot(arena.target.x - x, arena.target.y - y) - arena.target.radius
    expert.act(x, y, 0.0, dist, 0.0)
    first_path = list(expert.path)
    v, w = expert.label(x, y - 0.6, math.pi, MAX_LIN, 0.0, dist, 0.1)
    assert expert.path != first_path and math.dist(expert.path[0], (x, y - 0.6)) < 0.1, "planned again from here"
    assert v == pytest.approx(MAX_LIN - ACCEL_LIN * arena.control_period_s), "brakes from the measured speed"
    assert abs(w) == pytest.approx(ACCEL_ANG * arena.control_period_s), "starts turning back"


def test_label_turns_back_on_the_spot_to_a_target_the_driver_passed() -> None:
    # The policy drove past a close target (seen before) that is now behind it on the right: the
    # expert's label is to stop and turn right on the spot, not to drive on nor to search left.
    arena = make_arena(2.0, 2.0, start=(-1.0, 0.0, 0.0), target=(0.0, -0.3))
    expert = Expert(arena, ExpertConfig(search_first=True))
    expert.seen = True
    x, y, yaw = 0.5, 0.0, 0.0  # 0.5 m past the target, facing away
    dist = math.hypot(arena.target.x - x, arena.target.y - y) - arena.target.radius
    v, w = expert.label(x, y, yaw, 0.05, 0.0, dist, 5.0)
    assert v == 0.0 and w < 0.0
