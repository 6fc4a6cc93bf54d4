"""Occupancy grid from the sim's Arena and A* shortest paths.

The eval uses `shortest_path_length` as the SPL reference: the shortest collision-free
path for the robot's circumscribed disc from the start pose to the reach region around
the target (robot centre within `reach` of the cylinder's surface). The privileged expert
of `cerebra record` (expert.py) plans with `plan_path`.

Only numpy and the generated protos; works on any object with the Arena/Shape fields,
so tests can build arenas by hand (`cerebra.testsupport.arena`).
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np

from cerebra.common.geometry import surface_distance
from cerebra.common.robot import MOBILE_BASE
from cerebra.v1 import sim_pb2

DEFAULT_RESOLUTION_M = 0.05
SPL_RESOLUTION_M = 0.025
SQRT2 = math.sqrt(2.0)

Point = tuple[float, float]


# ---------------------------------------------------------------------------------------------
# Geometry


def shape_distance(shape: sim_pb2.Shape, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
    """Euclidean distance from points to the shape's surface (0 inside), vectorised."""
    return surface_distance(xs, ys, shape.x, shape.y, cylinder=shape.kind == sim_pb2.Shape.CYLINDER,
                            radius=shape.radius, yaw=shape.yaw, half_x=shape.half_x, half_y=shape.half_y)


# ---------------------------------------------------------------------------------------------
# Occupancy grid


@dataclass
class Grid:
    """Cells of `resolution` m covering the arena floor; `clearance[r, c]` = metres to the nearest
    obstacle surface from the cell centre, `blocked` = clearance < inflation radius."""

    origin_x: float
    origin_y: float
    resolution: float
    clearance: np.ndarray
    inflation: float
    blocked: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        self.blocked = self.clearance < self.inflation

    @property
    def shape(self) -> tuple[int, int]:
        return self.clearance.shape  # (rows = y, cols = x)

    def cell(self, x: float, y: float) -> tuple[int, int]:
        rows, cols = self.shape
        c = int(math.floor((x - self.origin_x) / self.resolution))
        r = int(math.floor((y - self.origin_y) / self.resolution))
        return min(max(r, 0), rows - 1), min(max(c, 0), cols - 1)

    def centre(self, r: int, c: int) -> Point:
        return (self.origin_x + (c + 0.5) * self.resolution, self.origin_y + (r + 0.5) * self.resolution)

    def free_at(self, x: float, y: float) -> bool:
        r, c = self.cell(x, y)
        return not self.blocked[r, c]

    def line_free(self, a: Point, b: Point) -> bool:
        """True when every sample of the segment a-b (every quarter cell) lies in a free cell."""
        n = max(1, int(math.ceil(math.dist(a, b) / (self.resolution * 0.25))))
        ts = np.linspace(0.0, 1.0, n + 1)
        xs = a[0] + (b[0] - a[0]) * ts
        ys = a[1] + (b[1] - a[1]) * ts
        rows, cols = self.shape
        cs = np.clip(np.floor((xs - self.origin_x) / self.resolution).astype(int), 0, cols - 1)
        rs = np.clip(np.floor((ys - self.origin_y) / self.resolution).astype(int), 0, rows - 1)
        return not bool(self.blocked[rs, cs].any())


def build_grid(arena: sim_pb2.Arena, obstacles: Iterable[sim_pb2.Shape] | None = None,
               resolution: float = DEFAULT_RESOLUTION_M, inflation: float | None = None,
               include_target: bool = True) -> Grid:
    """Occupancy grid of the arena inflated by the robot radius.

    `obstacles` replaces the arena's initial obstacles (e.g. GroundTruth.obstacles in stage3);
    `inflation` defaults to Arena.robot_radius. The target cylinder is an obstacle too.
    """
    inflation = float(arena.robot_radius or MOBILE_BASE.robot_radius) if inflation is None else inflation
    half_x, half_y = float(arena.half_x), float(arena.half_y)
    cols = max(1, int(math.ceil(2 * half_x / resolution)))
    rows = max(1, int(math.ceil(2 * half_y / resolution)))
    ox, oy = -cols * resolution / 2, -rows * resolution / 2
    xs = ox + (np.arange(cols) + 0.5) * resolution
    ys = oy + (np.arange(rows) + 0.5) * resolution
    gx, gy = np.meshgrid(xs, ys)  # shape (rows, cols)
    # Distance to the floor's edge: the outer walls' inner faces bound the floor.
    clearance = np.minimum.reduce([gx + half_x, half_x - gx, gy + half_y, half_y - gy])
    clearance = np.maximum(clearance, 0.0)
    shapes = list(arena.walls) + list(arena.obstacles if obstacles is None else obstacles)
    if include_target and arena.HasField("target"):
        shapes.append(arena.target)
    for shape in shapes:
        clearance = np.minimum(clearance, shape_distance(shape, gx, gy))
    return Grid(ox, oy, resolution, clearance, inflation)


# ---------------------------------------------------------------------------------------------
# A*

_NEIGHBOURS = [(-1, -1, SQRT2), (-1, 0, 1.0), (-1, 1, SQRT2), (0, -1, 1.0), (0, 1, 1.0),
               (1, -1, SQRT2), (1, 0, 1.0), (1, 1, SQRT2)]


def _nearest_free(grid: Grid, start: tuple[int, int]) -> tuple[int, int] | None:
    """The free cell nearest to `start` (the robot may start a little inside the inflation)."""
    if not grid.blocked[start]:
        return start
    free = np.argwhere(~grid.blocked)
    if free.size == 0:
        return None
    d2 = (free[:, 0] - start[0]) ** 2 + (free[:, 1] - start[1]) ** 2
    r, c = free[int(np.argmin(d2))]
    return int(r), int(c)


def astar(grid: Grid, start: tuple[int, int], goal_mask: np.ndarray, goal_point: Point) -> list[tuple[int, int]] | None:
    """8-connected A* from `start` to any cell where `goal_mask` is true (and free).

    Heuristic: straight-line distance to `goal_point` minus the farthest goal cell's distance
    from it (admissible for any goal region). Diagonal moves may not cut blocked corners.
    """
    rows, cols = grid.shape
    blocked = grid.blocked
    goal_ok = goal_mask & ~blocked
    if not goal_ok.any():
        return None
    res = grid.resolution
    gcx = (goal_point[0] - grid.origin_x) / res - 0.5
    gcy = (goal_point[1] - grid.origin_y) / res - 0.5
    ys, xs = np.nonzero(goal_ok)
    slack = float(np.max(np.hypot(xs - gcx, ys - gcy))) if len(xs) else 0.0

    def h(r: int, c: int) -> float:
        return max(0.0, math.hypot(c - gcx, r - gcy) - slack)

    g = {start: 0.0}
    parent: dict[tuple[int, int], tuple[int, int]] = {}
    heap = [(h(*start), 0.0, start)]
    closed: set[tuple[int, int]] = set()
    while heap:
        _, cost, node = heapq.heappop(heap)
        if node in closed:
            continue
        if goal_ok[node]:
            path = [node]
            while path[-1] in parent:
                path.append(parent[path[-1]])
            return path[::-1]
        closed.add(node)
        r, c = node
        for dr, dc, step in _NEIGHBOURS:
            nr, nc = r + dr, c + dc
            if not (0 <= nr < rows and 0 <= nc < cols) or blocked[nr, nc]:
                continue
            if dr and dc and (blocked[r + dr, c] or blocked[r, c + dc]):
                continue
            ncost = cost + step
            nxt = (nr, nc)
            if ncost < g.get(nxt, math.inf):
                g[nxt] = ncost
                parent[nxt] = node
                heapq.heappush(heap, (ncost + h(nr, nc), ncost, nxt))
    return None


def smooth(grid: Grid, points: Sequence[Point]) -> list[Point]:
    """Greedy string pulling: keep a waypoint only where the straight line would leave free space."""
    if len(points) <= 2:
        return list(points)
    out = [points[0]]
    i = 0
    while i < len(points) - 1:
        j = len(points) - 1
        while j > i + 1 and not grid.line_free(points[i], points[j]):
            j -= 1
        out.append(points[j])
        i = j
    return out


def densify(points: Sequence[Point], step: float) -> list[Point]:
    """Insert points every `step` metres along the polyline (so smoothing can move corners)."""
    out = [points[0]]
    for a, b in zip(points, points[1:], strict=False):
        n = max(1, int(math.ceil(math.dist(a, b) / step)))
        out.extend((a[0] + (b[0] - a[0]) * k / n, a[1] + (b[1] - a[1]) * k / n) for k in range(1, n + 1))
    return out


def taut(grid: Grid, points: Sequence[Point], passes: int = 4) -> list[Point]:
    """Pull an 8-connected grid path taut: smooth, densify, smooth again (approaches any-angle length)."""
    out = smooth(grid, points)
    for _ in range(passes):
        if len(out) <= 2:
            break
        out = smooth(grid, densify(out, grid.resolution))
    return out


def _straight_to_disc(grid: Grid, points: list[Point], centre: Point, radius: float) -> list[Point]:
    """From the earliest waypoint with a free straight shot, head for the disc's nearest point."""
    for i, p in enumerate(points):
        d = math.dist(p, centre)
        if d <= radius:
            return points[: i + 1]
        t = (d - radius) / d
        q = (p[0] + (centre[0] - p[0]) * t, p[1] + (centre[1] - p[1]) * t)
        if grid.line_free(p, q) or (i == 0 and len(points) == 1):
            return [*points[: i + 1], q]
    return points


def path_length(points: Sequence[Point]) -> float:
    return float(sum(math.dist(a, b) for a, b in zip(points, points[1:], strict=False)))


@dataclass
class Plan:
    """A planned path in world coordinates; `length` is metres from start to the reach region."""

    waypoints: list[Point]
    length: float
    ok: bool
    grid: Grid | None = None


def _clip_to_disc(points: list[Point], centre: Point, radius: float) -> list[Point]:
    """Cut the path where it first enters the disc (the goal region), so length is not overcounted."""
    for i in range(1, len(points)):
        if math.dist(points[i], centre) <= radius:
            a, b = points[i - 1], points[i]
            if math.dist(a, centre) <= radius:
                return points[:i]
            # Solve |a + t(b-a) - centre| = radius for the smallest t in [0, 1].
            dx, dy = b[0] - a[0], b[1] - a[1]
            fx, fy = a[0] - centre[0], a[1] - centre[1]
            qa, qb, qc = dx * dx + dy * dy, 2 * (fx * dx + fy * dy), fx * fx + fy * fy - radius * radius
            disc = max(qb * qb - 4 * qa * qc, 0.0)
            t = (-qb - math.sqrt(disc)) / (2 * qa) if qa > 0 else 0.0
            t = min(max(t, 0.0), 1.0)
            return [*points[:i], (a[0] + t * dx, a[1] + t * dy)]
    return points


def plan_path(arena: sim_pb2.Arena, start: Point | None = None, goal: Point | None = None,
              goal_radius: float | None = None, obstacles: Iterable[sim_pb2.Shape] | None = None,
              resolution: float = DEFAULT_RESOLUTION_M, inflation: float | None = None,
              reach: float = MOBILE_BASE.reach_m, grid: Grid | None = None) -> Plan:
    """Shortest path for the robot's disc from `start` (default Arena.start) to the goal region.

    Goal region default: robot centre within `reach` of the target cylinder's surface.
    Returns Plan(ok=False, length=inf) when no path exists.
    """
    grid = grid or build_grid(arena, obstacles=obstacles, resolution=resolution, inflation=inflation)
    sx, sy = (arena.start.x, arena.start.y) if start is None else start
    if goal is None:
        goal = (arena.target.x, arena.target.y)
        goal_radius = arena.target.radius + reach if goal_radius is None else goal_radius
    goal_radius = 0.0 if goal_radius is None else goal_radius
    if math.dist((sx, sy), goal) <= goal_radius:
        return Plan([(sx, sy)], 0.0, True, grid)
    rows, cols = grid.shape
    xs = grid.origin_x + (np.arange(cols) + 0.5) * grid.resolution
    ys = grid.origin_y + (np.arange(rows) + 0.5) * grid.resolution
    gx, gy = np.meshgrid(xs, ys)
    goal_mask = np.hypot(gx - goal[0], gy - goal[1]) <= max(goal_radius, grid.resolution * 0.75)
    start_cell = _nearest_free(grid, grid.cell(sx, sy))
    if start_cell is None:
        return Plan([], math.inf, False, grid)
    cells = astar(grid, start_cell, goal_mask, goal)
    if cells is None:
        return Plan([], math.inf, False, grid)
    points: list[Point] = [(sx, sy)] + [grid.centre(r, c) for r, c in cells]
    # The first cell centre is where the robot already is (within half a cell): drop it unless needed.
    if len(points) > 2 and grid.line_free(points[0], points[2]):
        points.pop(1)
    points = taut(grid, points)
    if goal_radius > 0:
        points = _straight_to_disc(grid, _clip_to_disc(points, goal, goal_radius), goal, goal_radius)
    else:
        points.append(goal)
    return Plan(points, path_length(points), True, grid)


def shortest_path_length(arena: sim_pb2.Arena, reach: float = MOBILE_BASE.reach_m,
                         resolution: float = SPL_RESOLUTION_M) -> float:
    """SPL reference length: start pose to the reach region of the target (m; inf if unreachable).

    A cell counts as free when its centre is clear of the robot's disc; the staircase border
    that leaves makes grid paths around corners ~1.5 resolutions too long, so the reference
    plans with the inflation reduced by half a cell (measured within 0.5 % of the exact
    geodesic around a wall at 0.025 m; see test_planning_astar.py).
    """
    radius = float(arena.robot_radius or MOBILE_BASE.robot_radius)
    return plan_path(arena, reach=reach, resolution=resolution, inflation=radius - 0.5 * resolution).length
