"""Objects on the map the camera has never looked at: where the target may still stand.

The lidar maps the target like any other object, so once no frontier is left and the camera has
not found it, it is one of the small mapped objects the camera never had in view (within the
range at which it finds the target). The nav brain drives to each in turn, nearest first, and
faces it; one it has faced without the camera seeing it (hidden from there) is given up.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from cerebra.brain.nav.grid import OccupancyMap

HALF_FOV_RAD = 0.4      # the part of the camera's view (61 deg across) where the detector finds the target
VIEW_M = 2.0            # ... and how far
MAX_OBJECT_M = 0.45     # bounding box of an object (the target, an obstacle), not a wall
MIN_OBJECT_CELLS = 3    # smaller: speckle
GIVE_UP_M = 0.3         # radius around an object given up


@dataclass(frozen=True)
class Unseen:
    x: float
    y: float


def unseen_objects(grid: OccupancyMap, near: tuple[float, float]) -> list[Unseen]:
    """Small mapped objects none of whose cells the camera has viewed, nearest to `near` first."""
    n, labels, stats, centroids = cv2.connectedComponentsWithStats(grid.occupied.astype(np.uint8), connectivity=8)
    viewed = np.zeros(n, bool)
    viewed[labels[grid.viewed]] = True
    max_cells = MAX_OBJECT_M / grid.resolution
    out = []
    for i in range(1, n):
        w, h, area = stats[i, cv2.CC_STAT_WIDTH], stats[i, cv2.CC_STAT_HEIGHT], stats[i, cv2.CC_STAT_AREA]
        if viewed[i] or area < MIN_OBJECT_CELLS or w > max_cells or h > max_cells:
            continue
        cx, cy = centroids[i]
        out.append(Unseen(grid.origin_x + (cx + 0.5) * grid.resolution, grid.origin_y + (cy + 0.5) * grid.resolution))
    return sorted(out, key=lambda u: math.dist(near, (u.x, u.y)))


def give_up(grid: OccupancyMap, u: Unseen) -> None:
    grid.mark_disc_viewed(u.x, u.y, GIVE_UP_M)
