"""Laser scan processing: the brain's scan summary, sector minima and scan points (robot frame).
The sector minima themselves are `cerebra.common.scan`'s, shared with `cerebra record`.

Scan convention (docs/CONTRACTS.md): ray i is at angle_min + i*angle_increment,
counter-clockwise from the robot's forward axis; +inf = nothing within range_max.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from cerebra.common.robot import MOBILE_BASE
from cerebra.common.scan import MAX_SCAN_RAYS, clean_ranges, scan_geometry_fault, sector_masks, sector_min


@dataclass(frozen=True)
class ScanView:
    """One scan, pre-digested for a control tick."""

    ok: bool                 # at least one finite range
    has_nan: bool            # NaN anywhere: the sensor is broken, stop
    angle_min: float
    angle_max: float
    angle_increment: float
    range_min: float
    range_max: float
    valid_ratio: float
    global_min: float        # range_max when nothing is hit (JSON has no inf)
    global_med: float
    front_min: float
    left_min: float
    right_min: float
    stamp: float
    points: np.ndarray       # (K, 2) float64 hit points in the robot frame
    n: int = 0               # number of rays (0 = no scan at all)
    nearest_m: tuple[float, float, float, float] = (math.inf,) * 4   # front, left, right, global; inf = no hit
    ranges: np.ndarray = field(default_factory=lambda: np.zeros(0))  # cleaned ranges, inf = no hit
    fault: str = ""          # the geometry is unusable (scan_geometry_fault): stop, undigested

    def summary(self, obstacle_distance: float, scan_age_s: float) -> dict[str, object]:
        """The `sensor_context.scan` object of the brain's `POST /act` (docs/CONTRACTS.md)."""
        base: dict[str, object] = {
            "ok": self.ok,
            "angle_min": self.angle_min,
            "angle_max": self.angle_max,
            "angle_increment": self.angle_increment,
            "range_min": self.range_min,
            "range_max": self.range_max,
            "ranges_valid_ratio": round(self.valid_ratio, 4),
            "scan_age_s": round(max(scan_age_s, 0.0), 4),
        }
        if not self.ok:
            base["reason"] = (self.fault or ("scan contains NaN" if self.has_nan else "empty scan" if self.n == 0
                              else "no finite range"))
            return base
        base.update({
            "global_min_m": round(self.global_min, 4),
            "global_med_m": round(self.global_med, 4),
            "front_min_m": round(self.front_min, 4),
            "left_min_m": round(self.left_min, 4),
            "right_min_m": round(self.right_min, 4),
            "obstacle_front": bool(self.front_min < obstacle_distance),
        })
        return base

    def unit_vectors(self) -> np.ndarray:
        """Per-ray unit vectors (robot frame) of this scan's layout."""
        return _unit_vectors(self.n, self.angle_min, self.angle_increment)

    def full(self) -> dict[str, object]:
        """The `sensor_context.scan_full` object (docs/CONTRACTS.md): every ray in mm, null = no hit."""
        return {"angle_min": self.angle_min, "angle_increment": self.angle_increment,
                "range_min": self.range_min, "range_max": self.range_max,
                "ranges": [round(float(x), 3) if math.isfinite(x) else None for x in self.ranges.tolist()]}


@lru_cache(maxsize=8)
def _unit_vectors(n: int, angle_min: float, inc: float) -> np.ndarray:
    """Per-ray unit vectors (robot frame), cached per scan layout."""
    ang = angle_min + inc * np.arange(n, dtype=np.float64)
    cs = np.stack([np.cos(ang), np.sin(ang)], axis=1)
    cs.setflags(write=False)
    return cs


def digest_scan(ranges, angle_min: float, angle_increment: float, range_min: float, range_max: float,
                stamp: float, front_deg: float = 15.0, side_deg: float = 20.0) -> ScanView:
    """Turn raw ranges into sector minima, summary statistics and robot-frame points; a scan whose
    geometry is unusable (`scan_geometry_fault`) comes back as `faulted_scan`, undigested."""
    r = np.asarray(ranges, dtype=np.float64)
    n = int(r.size)
    fault = scan_geometry_fault(n, angle_min, angle_increment, range_min, range_max)
    if fault:
        return faulted_scan(fault, n, stamp)
    inc = float(angle_increment) if n else 2 * math.pi
    rmax = float(range_max) if n else float("inf")
    has_nan = bool(np.isnan(r).any())
    if n == 0:
        return ScanView(False, has_nan, float(angle_min), float(angle_min), inc, float(range_min), rmax, 0.0,
                        rmax, rmax, rmax, rmax, rmax, stamp, np.zeros((0, 2)), 0)
    cs = _unit_vectors(n, float(angle_min), inc)
    front, left, right = sector_masks(n, float(angle_min), inc, float(front_deg), float(side_deg))
    r, valid = clean_ranges(r, range_min, rmax)
    ok = bool(valid.any()) and not has_nan
    vals = r[valid]
    # Sectors without a hit read as range_max for the controller and the brain's summary
    # (what policies are trained on); `nearest_m` keeps "no hit" as inf for the status.
    default = rmax if math.isfinite(rmax) else MOBILE_BASE.range_max
    nearest = (sector_min(r, front, math.inf), sector_min(r, left, math.inf), sector_min(r, right, math.inf),
               float(vals.min()) if vals.size else math.inf)
    f, lf, rt, g = (x if math.isfinite(x) else default for x in nearest)
    points = cs[valid] * vals[:, None]
    return ScanView(
        ok=ok, has_nan=has_nan, angle_min=float(angle_min), angle_max=float(angle_min + inc * (n - 1)),
        angle_increment=inc, range_min=float(range_min), range_max=rmax, valid_ratio=float(valid.mean()),
        global_min=g, global_med=float(np.median(vals)) if vals.size else default,
        front_min=f, left_min=lf, right_min=rt, stamp=float(stamp), points=points, n=n, nearest_m=nearest,
        ranges=r)


def faulted_scan(fault: str, n: int, stamp: float) -> ScanView:
    """A scan the loop must not drive on: no geometry, no points, no reading; `fault` says why."""
    inf = math.inf   # the geometry fields are 0 (JSON has no inf), the minima "no hit"
    return ScanView(False, False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, inf, inf, inf, inf, inf, float(stamp),
                    np.zeros((0, 2)), n, fault=fault)


@dataclass(frozen=True)
class LidarReading:
    """The nearest hits as the status reports them; None = no reading (no hit in range, or no scan)."""

    front_m: float | None = None
    left_m: float | None = None
    right_m: float | None = None
    global_m: float | None = None
    obstacle_front: bool = False


def lidar_reading(scan: ScanView | None, obstacle_distance: float) -> LidarReading:
    """The one place where "no hit" (inf) or "no scan" becomes "no reading" (None)."""
    if scan is None:
        return LidarReading()
    front, left, right, nearest = (x if math.isfinite(x) else None for x in scan.nearest_m)
    return LidarReading(front, left, right, nearest, front is not None and front < obstacle_distance)


def scan_from_proto(scan, front_deg: float = 15.0, side_deg: float = 20.0) -> ScanView:
    """Digest a `cerebra.v1.LaserScan`; one of more than MAX_SCAN_RAYS rays is refused before its ranges
    are copied."""
    n = len(scan.ranges)
    if n > MAX_SCAN_RAYS:
        return faulted_scan(scan_geometry_fault(n, 0.0, 1.0, 0.0, 1.0), n, scan.stamp)
    return digest_scan(np.array(scan.ranges, dtype=np.float64), scan.angle_min, scan.angle_increment, scan.range_min, scan.range_max, scan.stamp,
                       front_deg, side_deg)
