"""Distances to the arena's shapes, one definition for the sim (solvability checks) and the CLI's
privileged expert (its planning grid)."""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

Floats = npt.NDArray[np.float64]


def surface_distance(xs: Floats, ys: Floats, cx: float, cy: float, *, cylinder: bool, radius: float = 0.0,
                     yaw: float = 0.0, half_x: float = 0.0, half_y: float = 0.0) -> Floats:
    """Euclidean distance from points to the surface of a cylinder (centre, radius) or a box (centre, yaw,
    half extents); 0 inside. Vectorised over the points."""
    dx, dy = xs - cx, ys - cy
    if cylinder:
        return np.maximum(np.hypot(dx, dy) - radius, 0.0)
    c, s = math.cos(yaw), math.sin(yaw)
    lx = np.abs(c * dx + s * dy) - half_x
    ly = np.abs(-s * dx + c * dy) - half_y
    return np.asarray(np.hypot(np.maximum(lx, 0.0), np.maximum(ly, 0.0)), dtype=np.float64)
