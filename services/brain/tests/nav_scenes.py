"""Synthetic lidar sweeps for the nav brain's tests: exact ray casts against axis-aligned boxes and circles."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cerebra.brain.nav.context import FullScan, Pose
from cerebra.common.robot import MOBILE_BASE

N_RAYS = 360
INC = 2 * math.pi / N_RAYS


@dataclass(frozen=True)
class Box:
    x0: float
    y0: float
    x1: float
    y1: float


@dataclass(frozen=True)
class Circle:
    x: float
    y: float
    r: float


def _ray_box(ox: float, oy: float, c: float, s: float, b: Box) -> float:
    tmin, tmax = -math.inf, math.inf
    for o, d, lo, hi in ((ox, c, b.x0, b.x1), (oy, s, b.y0, b.y1)):
        if abs(d) < 1e-12:
            if not lo <= o <= hi:
                return math.inf
            continue
        t0, t1 = sorted(((lo - o) / d, (hi - o) / d))
        tmin, tmax = max(tmin, t0), min(tmax, t1)
    return tmin if tmax >= tmin > 0 else math.inf


def _ray_circle(ox: float, oy: float, c: float, s: float, k: Circle) -> float:
    fx, fy = ox - k.x, oy - k.y
    b = fx * c + fy * s
    disc = b * b - (fx * fx + fy * fy - k.r * k.r)
    if disc < 0:
        return math.inf
    t = -b - math.sqrt(disc)
    return t if t > 0 else math.inf


def room(half: float = 2.0, t: float = 0.05) -> list[Box]:
    """The four walls of a square room whose floor spans [-half, half]^2."""
    return [Box(-half - t, half, half + t, half + t), Box(-half - t, -half - t, half + t, -half),
            Box(half, -half, half + t, half), Box(-half - t, -half, -half, half)]


def sweep(pose: Pose, shapes: list[Box | Circle]) -> FullScan:
    """The sweep a 360-ray lidar at `pose` sees (inf = no hit within range_max)."""
    ranges = np.full(N_RAYS, np.inf)
    for i in range(N_RAYS):
        a = pose.yaw + i * INC
        c, s = math.cos(a), math.sin(a)
        best = min((_ray_box(pose.x, pose.y, c, s, sh) if isinstance(sh, Box) else
                    _ray_circle(pose.x, pose.y, c, s, sh)) for sh in shapes)
        ranges[i] = best if best <= MOBILE_BASE.range_max else np.inf
    return FullScan(0.0, INC, MOBILE_BASE.range_min, MOBILE_BASE.range_max, ranges)


def context_v2(pose: Pose, scan: FullScan, stamp: float = 0.0) -> dict[str, object]:
    """The request's sensor_context as the cerebellum sends it (docs/CONTRACTS.md, nav brain)."""
    ranges = [None if not math.isfinite(r) else round(float(r), 3) for r in scan.ranges]
    return {"source": "laser_scan", "version": 2, "scan": {"ok": True, "front_min_m": 1.0},
            "scan_full": {"angle_min": scan.angle_min, "angle_increment": scan.angle_increment,
                          "range_min": scan.range_min, "range_max": scan.range_max, "ranges": ranges},
            "pose": {"x": pose.x, "y": pose.y, "yaw": pose.yaw, "stamp": stamp}}

