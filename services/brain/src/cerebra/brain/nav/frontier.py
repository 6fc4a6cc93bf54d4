"""Frontiers: mapped-free cells the robot could stand on that border unmapped space."""

from __future__ import annotations

import cv2
import numpy as np

from cerebra.brain.nav.grid import OccupancyMap
from cerebra.brain.nav.search import INFLATION_M

MIN_CLUSTER_CELLS = 6   # smaller frontier pieces are holes between rays, not openings
_KERNEL = np.ones((3, 3), np.uint8)


def frontier_mask(grid: OccupancyMap, clearance: np.ndarray, min_clear_m: float = INFLATION_M,
                  min_cells: int = MIN_CLUSTER_CELLS) -> np.ndarray:
    """Free cells with an unknown 8-neighbour, at least `min_clear_m` from anything mapped (where the
    robot fits), in clusters of at least `min_cells`."""
    near_unknown = cv2.dilate(grid.unknown.astype(np.uint8), _KERNEL) > 0
    raw = (grid.free & near_unknown & (clearance >= min_clear_m)).astype(np.uint8)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(raw, connectivity=8)
    keep = np.zeros(n, bool)
    keep[1:] = stats[1:, cv2.CC_STAT_AREA] >= min_cells
    return keep[labels]
