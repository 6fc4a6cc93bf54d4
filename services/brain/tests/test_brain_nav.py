"""The nav brain's parts on synthetic sweeps (no processes): mapping, frontiers, planning, following,
target memory, and the policy's episode state."""

from __future__ import annotations

import base64
import logging
import math

import cv2
import numpy as np
import pytest
from brain_testutil import scene
from nav_scenes import Box, Circle, context_v2, room, sweep

from cerebra.brain.backends.nav import NavPolicy
from cerebra.brain.backends.rule import CAMERA_X_M, STOP_DIST_M, TARGET_RADIUS_M, RulePolicy, focal_px
from cerebra.brain.nav import follow, planner
from cerebra.brain.nav.context import Pose, parse
from cerebra.brain.nav.frontier import frontier_mask
from cerebra.brain.nav.grid import OccupancyMap
from cerebra.brain.nav.search import INFLATION_M, cost_grid
from cerebra.brain.nav.target import Sighting, TargetMemory, locate
from cerebra.brain.nav.unseen import HALF_FOV_RAD, VIEW_M, unseen_objects
from cerebra.brain.policy import Observation
from cerebra.brain.settings import BrainSettings
from cerebra.common.robot import MOBILE_BASE

# A room with an inner wall from the south wall up to y = 1.0 at x = 0: the east half is only
# reachable round the wall's north end.
INNER = Box(-0.05, -2.0, 0.05, 1.0)
WEST = Pose(-1.2, -1.2, 0.0)


def mapped(poses: list[Pose], shapes: list[Box | Circle]) -> OccupancyMap:
    grid = OccupancyMap.around(poses[0].x, poses[0].y)
    for p in poses:
        grid.integrate(sweep(p, shapes), p)
    return grid


def at(grid: OccupancyMap, x: float, y: float) -> tuple[int, int]:
    return grid.cell(x, y)


def wall_seen(grid: OccupancyMap, x: float, y: float) -> bool:
    """A hit marked in the cell at (x, y) or a neighbour (a surface on a cell border may fall either side)."""
    r, c = grid.cell(x, y)
    return bool(grid.occupied[r - 1:r + 2, c - 1:c + 2].any())


def test_walls_are_occupied_the_floor_free_and_behind_the_walls_unknown() -> None:
    grid = mapped([Pose(0.0, 0.0, 0.3)], room())
    assert wall_seen(grid, 2.0, 0.0) and wall_seen(grid, 0.5, -2.0)
    assert grid.free[at(grid, 1.0, 1.0)] and grid.free[at(grid, -1.5, 0.2)]
    assert grid.unknown[at(grid, 2.5, 0.0)] and grid.unknown[at(grid, 0.0, -2.6)]


def decode_png(b64: str) -> np.ndarray:
    img = cv2.imdecode(np.frombuffer(base64.b64decode(b64), np.uint8), cv2.IMREAD_UNCHANGED)
    assert img is not None
    return img


def test_map_png_is_grey_levels_with_row_zero_at_the_lowest_y() -> None:
    grid = mapped([Pose(0.0, 0.0, 0.0)], room())
    img = decode_png(grid.png_b64())
    assert img.shape == (grid.height, grid.width) and img.dtype == np.uint8
    assert set(np.unique(img).tolist()) == {0, 128, 255}
    south = at(grid, 0.0, -2.0)
    assert (img[south[0] - 1:south[0] + 2, south[1]] == 0).any() and south[0] < grid.height // 2   # the south wall lies in the low rows


def test_an_obstacle_that_moved_away_is_forgotten() -> None:
    pose = Pose(0.0, 0.0, 0.0)
    grid = OccupancyMap.around(0.0, 0.0)
    for _ in range(3):
        grid.integrate(sweep(pose, [*room(), Circle(1.0, 0.0, 0.15)]), pose)
    assert grid.occupied[at(grid, 0.86, 0.0)]
    for _ in range(8):
        grid.integrate(sweep(pose, room()), pose)
    assert not grid.occupied[at(grid, 0.86, 0.0)]


def test_a_room_seen_whole_has_no_frontier_but_one_behind_a_wall_has() -> None:
    closed = mapped([Pose(0.0, 0.0, 0.0)], room(1.5))
    assert not frontier_mask(closed, cost_grid(closed).map_clearance).any()
    hidden = mapped([WEST], [*room(), INNER])
    mask = frontier_mask(hidden, cost_grid(hidden).map_clearance)
    assert mask.any()
    path = planner.path_to_frontier(hidden, cost_grid(hidden), (WEST.x, WEST.y))
    assert path is not None and len(path) > 2


def test_path_goes_round_the_wall_with_the_robot_radius_to_spare() -> None:
    grid = mapped([WEST, Pose(-0.6, 1.5, 0.0), Pose(0.6, 1.5, -1.5)], [*room(), INNER])
    costs = cost_grid(grid)
    target = (1.2, -1.2)
    path = planner.path_to_target(grid, costs, (WEST.x, WEST.y), target)
    assert path is not None
    assert max(y for _, y in path) > 1.0 + INFLATION_M            # round the wall's north end
    for x, y in path[2:]:
        assert costs.map_clearance[grid.cell(x, y)] >= INFLATION_M
    end = math.dist(path[-1], target)
    assert planner.GOAL_MIN_M - costs.resolution <= end <= planner.GOAL_MAX_M + costs.resolution
    assert not planner.line_clear(grid, costs, (WEST.x, WEST.y), target)
    assert planner.line_clear(grid, costs, (-1.2, 1.5), (1.2, 1.5))


def test_following_turns_in_place_first_when_the_path_is_behind() -> None:
    path = [(-0.1 * k, 0.0) for k in range(20)]
    acts = follow.follow(path, Pose(0.0, 0.0, 0.0), 40, 0.1, follow.Obstacles(np.zeros((0, 2))))
    assert acts[0].linear_x == 0.0 and abs(acts[0].angular_z) > 0.5
    assert any(a.linear_x > 0.1 for a in acts[30:])   # then drives once it faces the way


def test_following_does_not_drive_into_a_scan_hit() -> None:
    pose = Pose(0.0, 0.0, 0.0)
    path = [(0.1 * k, 0.0) for k in range(30)]
    scan = sweep(pose, [Circle(0.7, 0.0, 0.1)])
    acts = follow.follow(path, pose, 40, 0.1, follow.Obstacles.from_scan(scan, pose))
    travelled = sum(a.linear_x * 0.1 for a in acts)
    assert 0.1 < travelled < 0.6 - follow.BODY_CLEAR_M + 0.03


def test_target_position_from_bearing_and_scan_range() -> None:
    pose = Pose(0.5, -0.5, math.pi / 2)
    scan = sweep(pose, [Circle(0.5, 1.5, 0.1)])      # 2.0 m ahead
    s = locate(pose, scan, 0.0, 1.7)                  # the image says 1.7 m: the lidar (1.9) agrees enough
    assert s is not None and (s.x, s.y) == (pytest.approx(0.5, abs=0.03), pytest.approx(1.5, abs=0.03))
    wrong = locate(pose, sweep(pose, [Circle(0.5, 0.2, 0.1)]), 0.0, 1.9)  # something else in front
    assert wrong is not None and wrong.y == pytest.approx(-0.5 + 2.0, abs=0.03)
    memory = TargetMemory()
    assert memory.position is None
    memory.add(s)
    assert memory.position == pytest.approx((s.x, s.y))


def test_context_without_version_2_is_not_used() -> None:
    pose = Pose(0.0, 0.0, 0.0)
    ctx = context_v2(pose, sweep(pose, room()))
    assert parse(ctx) is not None
    assert parse({**ctx, "version": 1}) is None
    assert parse({k: v for k, v in ctx.items() if k != "pose"}) is None
    assert parse({"source": "laser_scan", "scan": {"ok": True}}) is None


# -- the policy --------------------------------------------------------------------------------

def observe(pose: Pose, shapes: list[Box | Circle], image: np.ndarray, stamp: float = 0.0,
            instruction: str = "go to the white cylinder") -> Observation:
    small = cv2.resize(image, (160, 120), interpolation=cv2.INTER_AREA)
    return Observation(instruction, b"", "", context_v2(pose, sweep(pose, shapes), stamp), image_bgr=small)


@pytest.fixture
def policy() -> NavPolicy:
    return NavPolicy(BrainSettings.model_validate({}))


def test_nav_is_stateful_and_answers_a_chunk_with_its_debug_map(policy: NavPolicy) -> None:
    assert policy.stateless is False
    out = policy.infer(observe(WEST, [*room(), INNER], scene(width=0)))
    assert out.action_dt_s is not None and len(out.actions) >= 10
    debug = out.extra["debug"]
    assert debug["mode"] == "look_round" and debug["target"] is None
    assert debug["pose"] == [WEST.x, WEST.y, WEST.yaw]
    m = debug["map"]
    png = decode_png(m["png_b64"])
    assert png.shape == (m["height"], m["width"])
    assert len(str(debug)) < 64_000


def test_after_looking_round_it_explores_a_frontier(policy: NavPolicy) -> None:
    shapes = [*room(), INNER]
    for k in range(8):
        out = policy.infer(observe(Pose(WEST.x, WEST.y, follow.wrap(0.9 * k)), shapes, scene(width=0), 0.5 * k))
    assert out.extra["debug"]["mode"] == "explore"
    assert len(out.extra["debug"]["path"]) > 2
    assert any(a.linear_x > 0 for a in out.actions)


def test_target_in_view_hands_over_to_the_servo_and_is_remembered(policy: NavPolicy) -> None:
    pose = Pose(0.0, 0.0, 0.0)
    shapes = [*room(), Circle(1.1, 0.0, 0.1)]
    seen = policy.infer(observe(pose, shapes, scene(width=56)))
    assert seen.extra["debug"]["mode"] == "servo"
    rule = RulePolicy(BrainSettings.model_validate({})).servo(observe(pose, shapes, scene(width=56)))[0]
    assert seen.actions[0] == rule
    target = seen.extra["debug"]["target"]
    assert target == [pytest.approx(1.1, abs=0.1), pytest.approx(0.0, abs=0.1)]
    # Turned away, the target out of view: the remembered position leads back to it.
    away = Pose(0.0, 0.0, 2.5)
    later = policy.infer(observe(away, shapes, scene(width=0), 0.5))
    assert later.extra["debug"]["mode"] in ("goto_target", "face_target")
    assert later.actions[0].angular_z < 0   # the short way round to a target at bearing -2.5 rad


def test_reset_and_a_new_instruction_forget_the_episode(policy: NavPolicy) -> None:
    shapes = [*room(), Circle(1.1, 0.0, 0.1)]
    policy.infer(observe(Pose(0.0, 0.0, 0.0), shapes, scene(width=56)))
    policy.reset()
    out = policy.infer(observe(Pose(0.0, 0.0, 0.0), shapes, scene(width=0)))
    assert out.extra["debug"]["target"] is None and out.extra["debug"]["mode"] == "look_round"
    policy.infer(observe(Pose(0.0, 0.0, 0.0), shapes, scene(width=56)))
    other = policy.infer(observe(Pose(0.0, 0.0, 0.0), shapes, scene(width=0), instruction="find the cylinder"))
    assert other.extra["debug"]["target"] is None


def test_without_version_2_it_answers_like_the_rule_brain_and_says_so_once(
        policy: NavPolicy, caplog: pytest.LogCaptureFixture) -> None:
    rule = RulePolicy(BrainSettings.model_validate({}))
    img = cv2.resize(scene(cx=220, width=30), (160, 120), interpolation=cv2.INTER_AREA)
    old = Observation("go to the white cylinder", b"", "", {"source": "laser_scan", "scan": {"ok": True}},
                      image_bgr=img)
    with caplog.at_level(logging.WARNING, logger="cerebra.brain.nav"):
        first, second = policy.infer(old), policy.infer(old)
    assert first.actions == rule.infer(old).actions == second.actions
    assert "debug" not in first.extra
    assert len([r for r in caplog.records if "version 2" in r.getMessage()]) == 1


def test_chunk_covers_twice_the_time_between_requests_within_bounds(policy: NavPolicy) -> None:
    shapes = room()
    lengths = [len(policy.infer(observe(Pose(0.0, 0.0, 0.0), shapes, scene(width=0), t)).actions)
               for t in (0.0, 0.5, 1.0, 6.0, 11.0)]
    assert lengths[1] == lengths[2] == 10           # 2 Hz: ~1 s of actions
    assert lengths[4] == 50                          # 0.2 Hz: 5 s
    assert MOBILE_BASE.max_lin >= max(a.linear_x for a in policy.infer(
        observe(Pose(0.0, 0.0, 0.0), shapes, scene(width=0), 11.5)).actions)


def test_at_the_goal_ring_with_the_target_out_of_sight_it_turns_to_it_then_creeps_closer(policy: NavPolicy) -> None:
    target = (1.0, 0.0)
    shapes = [*room(), Circle(*target, 0.1)]
    policy.infer(observe(Pose(0.3, 0.0, 2.0), shapes, scene(width=0)))
    policy.memory.add(Sighting(*target, 1.0))     # seen earlier in the episode
    away = policy.infer(observe(Pose(0.3, 0.0, 2.0), shapes, scene(width=0), 0.5))  # on the ring, facing away
    assert away.extra["debug"]["mode"] == "face_target"
    assert away.actions[0].linear_x == 0.0 and away.actions[0].angular_z < -0.5    # not standing still
    facing = policy.infer(observe(Pose(0.3, 0.0, 0.0), shapes, scene(width=0), 1.0))  # facing it, not detected
    assert facing.actions[0].linear_x > 0.0
    travelled = sum(a.linear_x for a in facing.actions) * 0.1
    assert travelled <= 0.6 - STOP_DIST_M + 0.01                                   # never past the stop distance


def test_a_target_seen_nearer_than_the_hard_avoid_ahead_makes_it_back_off(policy: NavPolicy) -> None:
    pose = Pose(0.0, 0.0, 0.0)
    shapes = [*room(), Circle(0.45, 0.0, 0.1)]    # surface 0.35 m ahead
    out = policy.infer(observe(pose, shapes, scene(width=160, height=150, bottom=200)))
    assert out.extra["debug"]["mode"] == "servo"
    assert out.actions[0].linear_x < 0 and out.actions[0].angular_z == 0.0


def cylinder_view(bearing: float, surface_m: float) -> np.ndarray:
    """A 320x240 view of the target cylinder at `bearing` (rad, left positive), `surface_m` from the robot centre."""
    f = focal_px(240)
    half = math.asin(TARGET_RADIUS_M / (surface_m + TARGET_RADIUS_M - CAMERA_X_M))
    width = 2 * f * math.tan(half)
    return scene(cx=160 - f * math.tan(bearing), width=width, height=2.2 * width, bottom=235)


def test_a_target_within_reach_to_the_side_is_not_turned_into_the_hard_avoid(policy: NavPolicy) -> None:
    # stage4 seed 9: 0.36 m from the target, 0.4 rad to the side. Facing it puts it inside the
    # cerebellum's hard-avoid distance, which turns the robot away again, for ever: it never rests.
    pose = Pose(0.0, 0.0, 0.0)
    bearing, surface = -0.4, 0.35
    centre = surface + TARGET_RADIUS_M
    shapes = [*room(), Circle(centre * math.cos(bearing), centre * math.sin(bearing), TARGET_RADIUS_M)]
    out = policy.infer(observe(pose, shapes, cylinder_view(bearing, surface)))
    assert out.extra["debug"]["target"] is not None          # seen, and where it is
    assert all(a.linear_x == 0.0 and a.angular_z == 0.0 for a in out.actions)
    # Out of sight but remembered there (the next frame missed it): it still stays.
    later = policy.infer(observe(pose, shapes, scene(width=0), 0.5))
    assert all(a.linear_x == 0.0 and a.angular_z == 0.0 for a in later.actions)


GRID_POSES = [Pose(x, y, 0.0) for x in (-1.2, 0.0, 1.2) for y in (-1.2, 0.0, 1.2)]


def test_an_object_the_camera_never_had_in_view_is_unseen_until_it_has() -> None:
    shapes = [*room(), Circle(1.0, 1.0, 0.1)]
    grid = mapped(GRID_POSES, shapes)
    assert [(round(u.x, 1), round(u.y, 1)) for u in unseen_objects(grid, (0.0, 0.0))] == [(1.0, 1.0)]
    looking = Pose(-0.2, -0.2, math.pi / 4)              # facing it, 1.6 m away
    grid.mark_viewed(sweep(looking, shapes), looking, HALF_FOV_RAD, VIEW_M)
    assert unseen_objects(grid, (0.0, 0.0)) == []


def test_with_no_frontier_left_it_goes_to_look_at_an_object_the_camera_never_saw(policy: NavPolicy) -> None:
    # stage4 seed 18: the robot drove past the target with it outside the camera's view, mapped
    # everything, then turned in place for the rest of the episode.
    target = (1.0, 1.0)
    shapes = [*room(), Circle(*target, 0.1)]
    here = Pose(-1.2, -1.2, math.pi)                     # the target behind it
    policy.infer(observe(here, shapes, scene(width=0)))
    policy.grid = mapped(GRID_POSES, shapes)             # the lidar has mapped the whole room ...
    policy.looked = 2 * math.pi                          # ... the look round is done, the camera never saw it
    assert planner.path_to_frontier(policy.grid, cost_grid(policy.grid), (here.x, here.y)) is None
    out = policy.infer(observe(here, shapes, scene(width=0), 0.5))
    debug = out.extra["debug"]
    assert debug["mode"] == "inspect"
    assert math.dist(debug["path"][-1], target) < planner.GOAL_MAX_M + 0.1
    assert any(a.linear_x != 0.0 or a.angular_z != 0.0 for a in out.actions)


def test_a_narrow_opening_still_counts_as_a_frontier() -> None:
    # A mapped free room whose east wall has one opening the robot fits through, 0.6 m: the frontier
    # cells clear of its edges by the inflation radius are too few for the strict test.
    grid = OccupancyMap.around(0.0, 0.0)
    free = np.zeros_like(grid.logodds, bool)
    r0, c0 = grid.cell(-1.5, -1.5)
    r1, c1 = grid.cell(1.5, 1.5)
    free[r0:r1, c0:c1] = True
    grid.logodds[:] = 0.0
    grid.logodds[free] = -2.0
    grid.logodds[r0 - 1, c0 - 1:c1 + 1] = grid.logodds[r1, c0 - 1:c1 + 1] = 2.0
    grid.logodds[r0:r1, c0 - 1] = grid.logodds[r0:r1, c1] = 2.0
    ro, _ = grid.cell(0.0, 0.0)
    grid.logodds[ro - 5:ro + 7, c1] = 0.0                # the opening: 0.6 m of unknown cells
    costs = cost_grid(grid)
    assert not frontier_mask(grid, costs.map_clearance).any()   # the strict test finds nothing
    path = planner.path_to_frontier(grid, costs, (-1.0, 0.0))
    assert path is not None and path[-1][0] > 1.0


def test_done_when_the_target_is_within_reach_and_never_before(policy: NavPolicy) -> None:
    """The task contract: nav says done (with its reason) only once it rests at the target."""
    far = policy.infer(observe(Pose(0.0, 0.0, 0.0), [*room(), Circle(1.1, 0.0, 0.1)], scene(width=56)))
    assert far.extra["debug"]["mode"] == "servo" and far.done is None and far.progress.startswith("servo: ")
    assert policy.infer(observe(WEST, [*room(), INNER], scene(width=0), 0.5)).done is None   # looking round
    pose, bearing, surface = Pose(0.0, 0.0, 0.0), -0.4, 0.35
    centre = surface + TARGET_RADIUS_M
    shapes = [*room(), Circle(centre * math.cos(bearing), centre * math.sin(bearing), TARGET_RADIUS_M)]
    policy.reset()
    near = policy.infer(observe(pose, shapes, cylinder_view(bearing, surface), 1.0))
    assert near.done is not None and "within reach" in near.done


def test_done_at_the_servos_stop_distance_straight_ahead(policy: NavPolicy) -> None:
    surface = STOP_DIST_M
    shapes = [*room(), Circle(surface + TARGET_RADIUS_M, 0.0, TARGET_RADIUS_M)]
    out = policy.infer(observe(Pose(0.0, 0.0, 0.0), shapes, cylinder_view(0.0, surface)))
    assert all(a.linear_x == 0.0 and a.angular_z == 0.0 for a in out.actions[:1])
    assert out.done is not None and out.done.startswith("target reached")
