"""Footprint-aware collision check of a commanded twist (Nav2 collision monitor "approach" style).

The twist is integrated over a short horizon as a constant-curvature arc; at each
step the scan points are moved into the future robot frame and their clearance to
the footprint rectangle is measured. A step is unsafe when a point is closer than
the margin AND closer than it is now (so a robot that is already too close may
still move away). Scaling v and w by k keeps the same arc and delays the first
unsafe step by 1/k, so k = t_safe / horizon keeps the collision beyond the horizon.
`moving_clearance` does the same with tracked moving obstacles, each hit moving on at its
constant velocity while the robot drives the arc.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from cerebra.common.robot import MOBILE_BASE

# The mobile base's footprint, robot frame: x_min, x_max, y_min, y_max.
FOOTPRINT = MOBILE_BASE.footprint.as_tuple()
CIRCUMSCRIBED_R = MOBILE_BASE.robot_radius
_EPS_CLOSER = 0.002  # a point must get this much closer to count as approaching


@dataclass(frozen=True)
class SafetyResult:
    scale: float          # 1.0 = unchanged, 0.0 = blocked
    t_collision: float    # first unsafe time at the commanded speed (inf = none within the horizon)
    min_clearance: float  # current minimum clearance of the footprint to any scan point


def clearance(px: NDArray[np.float64], py: NDArray[np.float64], fp: tuple[float, float, float, float] = FOOTPRINT) -> NDArray[np.float64]:
    """Signed distance of points to the rectangle (negative inside)."""
    x0, x1, y0, y1 = fp
    dx = np.maximum(x0 - px, px - x1)
    dy = np.maximum(y0 - py, py - y1)
    outside = np.hypot(np.maximum(dx, 0.0), np.maximum(dy, 0.0))
    return np.where((dx < 0) & (dy < 0), np.maximum(dx, dy), outside)


def _times(horizon_s: float, step_s: float) -> NDArray[np.float64]:
    n = max(1, int(math.ceil(horizon_s / step_s)))
    return np.arange(1, n + 1, dtype=np.float64) * (horizon_s / n)


def _future_points(v: float, w: float, px: NDArray[np.float64], py: NDArray[np.float64],
                   t: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Points (world = robot frame now; (T, K) or (1, K)) in the robot frame after driving the arc for t (T,)."""
    th = w * t
    if abs(w) > 1e-9:
        x = v / w * np.sin(th)
        y = v / w * (1.0 - np.cos(th))
    else:
        x = v * t
        y = np.zeros_like(t)
    c, s = np.cos(th)[:, None], np.sin(th)[:, None]
    qx = px - x[:, None]
    qy = py - y[:, None]
    return c * qx + s * qy, -s * qx + c * qy   # R(-th) (p - pose)


def moving_clearance(v: float, w: float, points: NDArray[np.float64], velocities: NDArray[np.float64],
                     horizon_s: float = 1.5, step_s: float = 0.05,
                     fp: tuple[float, float, float, float] = FOOTPRINT) -> float:
    """The least clearance a moving obstacle's hit gets to the footprint over the horizon, counting only
    hits that come closer than they are now (inf when none does): the robot drives the arc (v, w), each
    hit moves on at its constant velocity (robot frame now)."""
    if points.shape[0] == 0:
        return math.inf
    t = _times(horizon_s, step_s)
    px = points[None, :, 0] + velocities[None, :, 0] * t[:, None]
    py = points[None, :, 1] + velocities[None, :, 1] * t[:, None]
    fx, fy = _future_points(v, w, px, py, t)
    ct = clearance(fx, fy, fp)
    c0 = clearance(points[:, 0], points[:, 1], fp)
    closer = ct < c0[None, :] - _EPS_CLOSER
    return float(ct[closer].min()) if closer.any() else math.inf


def check_twist(v: float, w: float, points: NDArray[np.float64], horizon_s: float = 1.0, step_s: float = 0.05,
                margin_m: float = 0.03, fp: tuple[float, float, float, float] = FOOTPRINT) -> SafetyResult:
    """How much the twist (v, w) must be scaled so the footprint stays clear of `points` for `horizon_s`."""
    if points.size == 0:
        return SafetyResult(1.0, math.inf, math.inf)
    # Only points the footprint could reach within the horizon matter.
    reach = CIRCUMSCRIBED_R + abs(v) * horizon_s + margin_m + 0.05
    near = points[(points[:, 0] ** 2 + points[:, 1] ** 2) <= reach * reach]
    if near.size == 0:
        return SafetyResult(1.0, math.inf, math.inf)
    px, py = near[:, 0], near[:, 1]
    c0 = clearance(px, py, fp)
    min_c = float(c0.min())
    if v == 0.0 and w == 0.0:
        return SafetyResult(1.0, math.inf, min_c)
    t = _times(horizon_s, step_s)
    fx, fy = _future_points(v, w, px[None, :], py[None, :], t)
    ct = clearance(fx, fy, fp)
    unsafe = ((ct < margin_m) & (ct < c0[None, :] - _EPS_CLOSER)).any(axis=1)
    if not unsafe.any():
        return SafetyResult(1.0, math.inf, min_c)
    j = int(np.argmax(unsafe))
    t_hit = float(t[j])
    t_safe = float(t[j - 1]) if j > 0 else 0.0
    return SafetyResult(max(0.0, min(1.0, t_safe / horizon_s)), t_hit, min_c)
