"""Cost grids and best-first search (A*, or Dijkstra without a heuristic) on the occupancy map.

Costs per cell: impassable where the robot's body would touch a mapped obstacle, very dear
inside the inflation radius (MOBILE_BASE.robot_radius: only a robot already standing there,
e.g. after the servo's final approach, should path through it), and a little dearer near
obstacles, so paths keep to the middle of corridors. Unknown cells cost extra (optimistic
planning toward a goal the robot has not mapped the way to).
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass

import numpy as np

from cerebra.brain.nav.grid import Cell, OccupancyMap
from cerebra.common.robot import MOBILE_BASE

BODY_M = MOBILE_BASE.footprint.half_width + 0.03   # closer than this to an obstacle: impassable
INFLATION_M = MOBILE_BASE.robot_radius
SOFT_M = 0.65          # beyond this clearance a cell costs the base cost
SOFT_GAIN = 3.0        # extra cost at the inflation edge
LETHAL_COST = 200.0    # inside the inflation
UNKNOWN_COST = 1.5     # factor for unmapped cells
SQRT2 = math.sqrt(2.0)
_STEPS = ((0, 1, 1.0), (0, -1, 1.0), (1, 0, 1.0), (-1, 0, 1.0),
          (1, 1, SQRT2), (1, -1, SQRT2), (-1, 1, SQRT2), (-1, -1, SQRT2))


PLAN_FACTOR = 2       # planning cells are this many map cells across (0.1 m): A* in Python stays fast


@dataclass(frozen=True)
class CostGrid:
    """Planning cells (PLAN_FACTOR x PLAN_FACTOR map cells each) with their costs."""

    origin_x: float
    origin_y: float
    resolution: float
    cost: np.ndarray            # per planning cell, inf = impassable
    clearance: np.ndarray       # per planning cell: metres to the nearest occupied map cell (worst of its cells)
    map_clearance: np.ndarray   # the same per map cell

    def cell(self, x: float, y: float) -> Cell:
        return int(math.floor((y - self.origin_y) / self.resolution)), int(math.floor((x - self.origin_x) / self.resolution))

    def centre(self, c: Cell) -> tuple[float, float]:
        return self.origin_x + (c[1] + 0.5) * self.resolution, self.origin_y + (c[0] + 0.5) * self.resolution

    def inside(self, c: Cell) -> bool:
        return 0 <= c[0] < self.cost.shape[0] and 0 <= c[1] < self.cost.shape[1]


def blocks(a: np.ndarray, how: str, k: int = PLAN_FACTOR) -> np.ndarray:
    """Reduce each k x k block of `a` by `how` ("min", "max", "mean")."""
    h, w = a.shape[0] // k * k, a.shape[1] // k * k
    b = a[:h, :w].reshape(h // k, k, w // k, k)
    return getattr(b, how)(axis=(1, 3))


def cost_grid(grid: OccupancyMap) -> CostGrid:
    fine = grid.clearance()
    clear = blocks(fine, "min")
    unknown = blocks(grid.unknown.astype(np.float32), "mean") > 0.5
    soft = SOFT_GAIN * np.clip((SOFT_M - clear) / (SOFT_M - INFLATION_M), 0.0, 1.0)
    cost = (1.0 + soft) * np.where(unknown, UNKNOWN_COST, 1.0)
    cost = np.where(clear < INFLATION_M, LETHAL_COST, cost)
    cost = np.where(clear < BODY_M, np.inf, cost).astype(np.float64)
    cost[0, :] = cost[-1, :] = np.inf
    cost[:, 0] = cost[:, -1] = np.inf
    return CostGrid(grid.origin_x, grid.origin_y, grid.resolution * PLAN_FACTOR, cost, clear, fine)


def search(cost: np.ndarray, start: Cell, goal: np.ndarray, toward: Cell | None = None,
           slack_cells: float = 0.0) -> list[Cell] | None:
    """Cheapest 8-connected path from `start` to any cell of the `goal` mask (None when none is reachable).

    With `toward`, A* with the octile distance to that cell less `slack_cells` as heuristic
    (admissible when every goal cell lies within `slack_cells` of it); otherwise Dijkstra,
    which finds the nearest goal cell. The start cell itself may be impassable (the robot is there).
    The map border must be impassable (cost_grid makes it so).
    """
    h, w = cost.shape
    if not (0 <= start[0] < h and 0 <= start[1] < w):
        return None
    flat_cost = cost.reshape(-1).tolist()
    flat_goal = goal.reshape(-1).tolist()
    s = start[0] * w + start[1]
    steps = [(dr * w + dc, d) for dr, dc, d in _STEPS]
    ty, tx = toward if toward is not None else (0, 0)
    k_diag = SQRT2 - 1.0

    def heuristic(i: int) -> float:
        if toward is None:
            return 0.0
        dy, dx = abs(i // w - ty), abs(i % w - tx)
        return max(0.0, (dx + k_diag * dy if dx > dy else dy + k_diag * dx) - slack_cells)

    inf = math.inf
    best = [inf] * (h * w)
    best[s] = 0.0
    parent: dict[int, int] = {}
    done = bytearray(h * w)
    heap = [(heuristic(s), 0.0, s)]
    while heap:
        _, g, i = heapq.heappop(heap)
        if done[i]:
            continue
        done[i] = 1
        if flat_goal[i]:
            return _walk_back(parent, i, w)
        for off, d in steps:
            j = i + off
            ng = g + d * flat_cost[j]
            if ng < best[j] and not done[j]:
                best[j] = ng
                parent[j] = i
                heapq.heappush(heap, (ng + heuristic(j), ng, j))
    return None


def _walk_back(parent: dict[int, int], i: int, w: int) -> list[Cell]:
    out = [(i // w, i % w)]
    while i in parent:
        i = parent[i]
        out.append((i // w, i % w))
    out.reverse()
    return out


def disc(shape: tuple[int, int], centre: Cell, r_min_cells: float, r_max_cells: float) -> np.ndarray:
    """Cells whose centre lies between r_min and r_max cells of `centre` (a ring; r_min 0 = a disc)."""
    rows, cols = np.ogrid[:shape[0], :shape[1]]
    d = np.hypot(rows - centre[0], cols - centre[1])
    return (d >= r_min_cells) & (d <= r_max_cells)


def to_world(grid: CostGrid, cells: list[Cell], every: int = 1) -> list[tuple[float, float]]:
    """Cell path -> world points, thinned to every `every`-th cell (the last one always kept)."""
    if not cells:
        return []
    keep = cells[::every]
    if keep[-1] != cells[-1]:
        keep.append(cells[-1])
    return [grid.centre(c) for c in keep]
