"""What to drive toward this request: the remembered target, else the nearest frontier."""

from __future__ import annotations

import math

import numpy as np

from cerebra.brain.backends.rule import TARGET_RADIUS_M
from cerebra.brain.nav.frontier import MIN_CLUSTER_CELLS, frontier_mask
from cerebra.brain.nav.grid import OccupancyMap
from cerebra.brain.nav.search import BODY_M, INFLATION_M, CostGrid, blocks, disc, search, to_world
from cerebra.common.robot import MOBILE_BASE

Point = tuple[float, float]
# Goal ring around the target's centre, from which the servo finishes: just outside the reach, well
# clear of the cerebellum's hard avoid (the servo then stops inside the reach, facing the target).
GOAL_MIN_M = TARGET_RADIUS_M + MOBILE_BASE.reach_m - 0.05
GOAL_MAX_M = TARGET_RADIUS_M + MOBILE_BASE.reach_m + 0.2
LEAVE_M = 0.2


def path_to_target(grid: OccupancyMap, costs: CostGrid, start: Point, target: Point) -> list[Point] | None:
    """Cheapest path from `start` into the ring around the target from which the servo finishes."""
    t = costs.cell(*target)
    res = costs.resolution
    goal = disc(costs.cost.shape, t, GOAL_MIN_M / res, GOAL_MAX_M / res) & np.isfinite(costs.cost)
    cells = search(costs.cost, costs.cell(*start), goal, toward=t, slack_cells=GOAL_MAX_M / res)
    return None if cells is None else to_world(costs, cells)


# Frontier tests, strict first: far openings are seen through sparse rays, ragged and speckled,
# so when no frontier passes the strict test a looser one still leads there.
FRONTIER_TESTS = ((INFLATION_M, MIN_CLUSTER_CELLS), (BODY_M, 2))


def path_to_frontier(grid: OccupancyMap, costs: CostGrid, start: Point) -> list[Point] | None:
    """Cheapest path to the nearest frontier (None when the reachable map has none left)."""
    for min_clear, min_cells in FRONTIER_TESTS:
        goal = blocks(frontier_mask(grid, costs.map_clearance, min_clear, min_cells), "max") & np.isfinite(costs.cost)
        cells = search(costs.cost, costs.cell(*start), goal) if goal.any() else None
        if cells is not None:
            return to_world(costs, cells)
    return None


def line_clear(grid: OccupancyMap, costs: CostGrid, start: Point, target: Point) -> bool:
    """The robot's disc can drive straight from `start` to the target's goal ring on the map."""
    dx, dy = target[0] - start[0], target[1] - start[1]
    length = math.hypot(dx, dy) - GOAL_MAX_M
    if length <= 0:
        return True
    n = max(2, int(length / (grid.resolution / 2)))
    clear = costs.map_clearance
    total = length + GOAL_MAX_M
    for k in range(n + 1):
        along = k / n * length
        if along < LEAVE_M:
            continue   # the robot may stand close to something; what counts is the way ahead
        c = grid.cell(start[0] + along / total * dx, start[1] + along / total * dy)
        if grid.inside(c) and clear[c] < INFLATION_M:
            return False
    return True


def path_length(path: list[Point]) -> float:
    return sum(math.hypot(b[0] - a[0], b[1] - a[1]) for a, b in zip(path, path[1:], strict=False))
