"""Privileged expert driver for recording demonstrations.

It plans an A* path on the arena's occupancy grid (from the sim's Arena message,
with a clearance margin so demonstrations keep away from walls and never trip the
cerebellum's hard avoid, `MOBILE_BASE.hard_avoid_m`) and steers toward a lookahead
point on that path from the ground-truth pose (turning on the spot when it is far
off the heading). Every command respects the cerebellum's limits (max speed and acceleration
ramp), so a policy that imitates it asks for twists the safety loop will pass
through unchanged. It ends at rest facing the target, inside the reach distance.

With `search_first` it first turns on the spot (counter-clockwise, as the rule and nav brains
search) until the target is in the camera's view with a clear line of sight, and only then drives
the path (after a full turn without a sight of it, e.g. behind a wall, it drives the path anyway).
A policy that sees only the camera and the scan cannot know which way an unseen target lies, so
demonstrations that turn toward it by the shorter side teach it an average of two turns.

`label` is the expert as a DAgger teacher: the command it would give in a state another driver (a
policy) reached, ramped from that driver's measured velocity and replanned when the robot is off
the path.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from cerebra.cli.planning import Grid, Point, build_grid, plan_path
from cerebra.common.robot import MOBILE_BASE

# The cerebellum's default acceleration ramp (its accel_lin / accel_ang settings): the expert never asks for more.
ACCEL_LIN = 0.5
ACCEL_ANG = 2.0
SEEN_HALF_ANGLE_RAD = 0.4   # the target counts as seen inside this much of the camera's 0.54 rad half-view
OFF_PATH_M = 0.15  # label(): farther than this from the planned path, plan again from where the robot is


@dataclass(frozen=True)
class ExpertConfig:
    """Tuning of the expert; the defaults keep well inside the cerebellum's envelope."""

    max_lin: float = MOBILE_BASE.max_lin
    max_ang: float = MOBILE_BASE.max_ang
    accel_lin: float = ACCEL_LIN
    accel_ang: float = ACCEL_ANG
    cruise_ang: float = 1.2  # turn rate used while driving (leaves headroom below max_ang)
    lookahead_m: float = 0.3
    stop_distance_m: float = 0.45  # target surface distance to stop at: between hard_avoid_m and reach_m
    rotate_in_place_rad: float = 0.6  # heading error above which the robot turns on the spot
    face_tolerance_rad: float = 0.12
    grid_res_m: float = 0.05
    margin_m: float = 0.10  # clearance beyond the robot radius: keeps walls out of the hard-avoid sector
    replan_period_s: float = 1.0  # only when obstacles move
    search_first: bool = False  # turn on the spot until the camera sees the target (see the module docstring)


def _step_toward(value: float, target: float, max_delta: float) -> float:
    return value + max(-max_delta, min(max_delta, target - value))


def plan(arena: Any, x: float, y: float, cfg: ExpertConfig, obstacles: list[Any] | None = None) -> list[tuple[float, float]] | None:
    """A* (cerebra.cli.planning) from (x, y) to the stop circle around the target, with extra clearance.

    The margin keeps the lidar's front sector clear of the hard-avoid distance along the path;
    it shrinks when a narrow passage leaves no path otherwise. None when unreachable.
    """
    radius = float(arena.robot_radius or MOBILE_BASE.robot_radius)
    goal_radius = float(arena.target.radius) + cfg.stop_distance_m - 0.03
    for margin in (cfg.margin_m, cfg.margin_m / 2, 0.01):
        p = plan_path(arena, start=(x, y), goal=(arena.target.x, arena.target.y), goal_radius=goal_radius,
                      obstacles=obstacles, resolution=cfg.grid_res_m, inflation=radius + margin)
        if p.ok and p.waypoints:
            return p.waypoints
    return None


# ---------------------------------------------------------------- following a path


def wrap_angle(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def closest_on_path(path: Sequence[Point], p: Point, start_index: int = 0) -> tuple[int, Point, float]:
    """(segment index, closest point, distance) of `p` to the polyline, searching from `start_index`."""
    best = (start_index, path[min(start_index, len(path) - 1)], math.inf)
    for i in range(start_index, max(len(path) - 1, start_index + 1)):
        a = path[i]
        b = path[min(i + 1, len(path) - 1)]
        dx, dy = b[0] - a[0], b[1] - a[1]
        seg2 = dx * dx + dy * dy
        t = 0.0 if seg2 == 0 else min(max(((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / seg2, 0.0), 1.0)
        q = (a[0] + t * dx, a[1] + t * dy)
        d = math.dist(p, q)
        if d < best[2]:
            best = (i, q, d)
    return best


def lookahead_point(path: Sequence[Point], p: Point, lookahead: float, start_index: int = 0) -> tuple[Point, int]:
    """The point `lookahead` metres further along the path from the closest point to `p`."""
    if len(path) == 1:
        return path[0], 0
    i, q, _ = closest_on_path(path, p, start_index)
    remaining = lookahead
    cur = q
    while i < len(path) - 1:
        nxt = path[i + 1]
        seg = math.dist(cur, nxt)
        if seg >= remaining:
            t = remaining / seg if seg > 0 else 0.0
            return (cur[0] + t * (nxt[0] - cur[0]), cur[1] + t * (nxt[1] - cur[1])), i
        remaining -= seg
        cur = nxt
        i += 1
    return path[-1], len(path) - 2


# ---------------------------------------------------------------- controller


@dataclass
class Expert:
    """Follows the planned path within the cerebellum's limits; call `act` once per control period."""

    arena: Any
    cfg: ExpertConfig = field(default_factory=ExpertConfig)
    path: list[tuple[float, float]] = field(default_factory=list)
    v: float = 0.0
    w: float = 0.0
    _progress: int = 0
    _last_plan_t: float = -math.inf
    moving: bool = False

    def __post_init__(self) -> None:
        self.moving = any(getattr(o, "moving", False) for o in self.arena.obstacles)
        self.dt = float(self.arena.control_period_s or 0.1)
        self.seen = not self.cfg.search_first
        self._searched_rad = 0.0
        self._sight: Grid | None = (build_grid(self.arena, resolution=self.cfg.grid_res_m, inflation=0.01,
                                               include_target=False) if self.cfg.search_first else None)

    def target_in_view(self, x: float, y: float, yaw: float) -> bool:
        """The target lies inside the camera's central view, and no wall or obstacle hides it."""
        tgt = self.arena.target
        bearing = wrap_angle(math.atan2(tgt.y - y, tgt.x - x) - yaw)
        if abs(bearing) > SEEN_HALF_ANGLE_RAD:
            return False
        return self._sight is None or self._sight.line_free((x, y), (tgt.x, tgt.y))

    def replan(self, x: float, y: float, sim_time: float, obstacles: list[Any] | None = None) -> bool:
        path = plan(self.arena, x, y, self.cfg, obstacles)
        self._last_plan_t = sim_time
        if path is None:
            return False
        self.path, self._progress = path, 0
        return True

    def act(self, x: float, y: float, yaw: float, target_surface_m: float, sim_time: float,
            obstacles: list[Any] | None = None) -> tuple[float, float]:
        """Next (linear_x, angular_z) from the ground-truth pose and distance to the target's surface."""
        cfg = self.cfg
        if not self.seen and (self.target_in_view(x, y, yaw) or self._searched_rad >= 2 * math.pi):
            self.seen = True
        if not self.seen:
            self._searched_rad += abs(self.w) * self.dt
            return self._ramp(0.0, cfg.cruise_ang)
        if not self.path or (self.moving and sim_time - self._last_plan_t >= cfg.replan_period_s):
            self.replan(x, y, sim_time, obstacles)
        tgt = self.arena.target
        if target_surface_m <= cfg.stop_distance_m or not self.path:
            # arrived (or no plan): brake, and turn on the spot to face the target
            v_des = 0.0
            err = wrap_angle(math.atan2(tgt.y - y, tgt.x - x) - yaw)
            w_des = 0.0 if abs(err) < cfg.face_tolerance_rad else math.copysign(min(cfg.cruise_ang, 2.0 * abs(err)), err)
            if not self.path and target_surface_m > cfg.stop_distance_m:
                w_des = 0.0
        else:
            lx, ly = self._lookahead(x, y)
            alpha = wrap_angle(math.atan2(ly - y, lx - x) - yaw)
            if abs(alpha) > cfg.rotate_in_place_rad:
                v_des = 0.0
                w_des = math.copysign(min(cfg.cruise_ang, 2.5 * abs(alpha)), alpha)
            else:
                dist = math.hypot(lx - x, ly - y) or cfg.lookahead_m
                v_des = cfg.max_lin * max(0.3, math.cos(alpha))
                w_des = v_des * 2.0 * math.sin(alpha) / dist
                if abs(w_des) > cfg.cruise_ang:
                    v_des *= cfg.cruise_ang / abs(w_des)
                    w_des = math.copysign(cfg.cruise_ang, w_des)
            # brake so the robot comes to rest at the stop distance (a bit early for the ramp's lag)
            room = max(0.0, target_surface_m - cfg.stop_distance_m)
            v_des = min(v_des, math.sqrt(2.0 * cfg.accel_lin * 0.8 * room))
        return self._ramp(v_des, w_des)

    def label(self, x: float, y: float, yaw: float, v: float, w: float, target_surface_m: float,
              sim_time: float, obstacles: list[Any] | None = None) -> tuple[float, float]:
        """The expert's command in a state another driver reached: the ramp starts from the measured
        velocity (v, w), and the path is planned again when the robot has left it."""
        self.v, self.w = v, w
        if self.path and closest_on_path(self.path, (x, y), self._progress)[2] > OFF_PATH_M:
            self.path = []
        return self.act(x, y, yaw, target_surface_m, sim_time, obstacles)

    def _ramp(self, v_des: float, w_des: float) -> tuple[float, float]:
        """The command toward (v_des, w_des) within the speed limits and the acceleration ramp."""
        cfg = self.cfg
        v_des = max(-cfg.max_lin, min(cfg.max_lin, v_des))
        w_des = max(-cfg.max_ang, min(cfg.max_ang, w_des))
        self.v = _step_toward(self.v, v_des, cfg.accel_lin * self.dt)
        self.w = _step_toward(self.w, w_des, cfg.accel_ang * self.dt)
        if abs(self.v) < 1e-6:
            self.v = 0.0
        if abs(self.w) < 1e-6:
            self.w = 0.0
        return self.v, self.w

    def _lookahead(self, x: float, y: float) -> tuple[float, float]:
        point, self._progress = lookahead_point(self.path, (x, y), self.cfg.lookahead_m, self._progress)
        return point
