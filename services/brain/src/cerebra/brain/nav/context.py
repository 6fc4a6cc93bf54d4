"""The request's sensor_context version 2 (docs/CONTRACTS.md, "nav brain"): full scan and odometry pose."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from cerebra.brain.policy import finite


@dataclass(frozen=True)
class Pose:
    """Odometry pose: metres and radians in the odometry frame."""

    x: float
    y: float
    yaw: float


@dataclass(frozen=True)
class FullScan:
    """One lidar sweep; `ranges[i]` is at angle_min + i * angle_increment (robot frame, CCW), inf = no hit."""

    angle_min: float
    angle_increment: float
    range_min: float
    range_max: float
    ranges: np.ndarray

    @property
    def angles(self) -> np.ndarray:
        return self.angle_min + self.angle_increment * np.arange(self.ranges.size)

    def range_at(self, bearing: float, half_width: int = 2) -> float:
        """Smallest finite range of the rays within `half_width` rays of `bearing` (inf when none hit)."""
        n = self.ranges.size
        centre = round((bearing - self.angle_min) / self.angle_increment)
        idx = [(centre + k) % n for k in range(-half_width, half_width + 1)]
        vals = self.ranges[idx]
        vals = vals[np.isfinite(vals)]
        return float(vals.min()) if vals.size else math.inf


@dataclass(frozen=True)
class NavContext:
    scan: FullScan
    pose: Pose
    stamp: float


def _ranges(raw: Any) -> np.ndarray | None:
    if not isinstance(raw, list) or not raw:
        return None
    out = np.full(len(raw), np.inf)
    for i, v in enumerate(raw):
        f = finite(v)
        if f is not None and f > 0:
            out[i] = f
    return out


def parse(ctx: dict[str, Any] | None) -> NavContext | None:
    """The v2 scan and pose, or None when the request does not carry them (an older cerebellum)."""
    if not isinstance(ctx, dict) or finite(ctx.get("version")) is None or float(ctx["version"]) < 2:
        return None
    scan, pose = ctx.get("scan_full"), ctx.get("pose")
    if not isinstance(scan, dict) or not isinstance(pose, dict):
        return None
    nums = [finite(scan.get(k)) for k in ("angle_min", "angle_increment", "range_min", "range_max")]
    xyz = [finite(pose.get(k)) for k in ("x", "y", "yaw")]
    ranges = _ranges(scan.get("ranges"))
    if ranges is None or any(v is None for v in nums + xyz):
        return None
    a0, inc, rmin, rmax = (float(v) for v in nums if v is not None)
    x, y, yaw = (float(v) for v in xyz if v is not None)
    if inc <= 0 or rmax <= rmin:
        return None
    ranges[ranges > rmax] = np.inf
    stamp = finite(pose.get("stamp"))
    return NavContext(FullScan(a0, inc, rmin, rmax, ranges), Pose(x, y, yaw), stamp if stamp is not None else 0.0)
