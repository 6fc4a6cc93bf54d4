"""The lidar scan's sector minima, one definition for everyone who needs them: the cerebellum
(what the brain is told in `sensor_context.scan`) and `cerebra record` (what a policy is trained
on as `observation.state`), so training and serving can never drift apart."""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
import numpy.typing as npt

Floats = npt.NDArray[np.float64]
Mask = npt.NDArray[np.bool_]

FRONT_DEG = 15.0   # front sector: +-15 deg around straight ahead
SIDE_DEG = 20.0    # side sectors: +-20 deg around +-90 deg


def _wrap(a: Floats) -> Floats:
    return (a + np.pi) % (2 * np.pi) - np.pi


@lru_cache(maxsize=8)
def sector_masks(n: int, angle_min: float, inc: float, front_deg: float = FRONT_DEG,
                 side_deg: float = SIDE_DEG) -> tuple[Mask, Mask, Mask]:
    """(front, left, right) boolean ray masks, cached per scan layout (read-only arrays)."""
    ang = angle_min + inc * np.arange(n, dtype=np.float64)
    eps = 1e-6
    front = np.abs(_wrap(ang)) <= math.radians(front_deg) + eps
    left = np.abs(_wrap(ang - np.pi / 2)) <= math.radians(side_deg) + eps
    right = np.abs(_wrap(ang + np.pi / 2)) <= math.radians(side_deg) + eps
    for arr in (front, left, right):
        arr.setflags(write=False)
    return front, left, right


def clean_ranges(ranges: Floats, range_min: float, range_max: float) -> tuple[Floats, Mask]:
    """(ranges with every non-hit as inf, mask of the hits). A hit below range_min is kept at
    range_min (never hide a near obstacle); NaN, inf and anything beyond range_max is no hit."""
    finite = np.isfinite(ranges)
    r = np.where(finite, np.maximum(ranges, range_min), np.inf)
    valid = finite & (r <= range_max)
    return np.where(valid, r, np.inf), valid


def sector_min(r: Floats, mask: Mask, default: float) -> float:
    """Nearest hit in the sector of a cleaned scan, `default` (range_max) when it has none."""
    vals = r[mask]
    vals = vals[np.isfinite(vals)]
    return float(vals.min()) if vals.size else default


# The most rays a LaserScan may carry (docs/CONTRACTS.md; the sim sends 360). A bigger scan is refused
# undigested: its cost per tick grows with the ray count (100,000 rays slowed the loop to ~2 Hz).
MAX_SCAN_RAYS = 4096
_FULL_TURN = 2 * math.pi + 1e-6


def scan_geometry_fault(n: int, angle_min: float, angle_increment: float, range_min: float,
                        range_max: float) -> str:
    """Why a scan of `n` rays with this geometry cannot be trusted ("" when it can): too many rays,
    a non-finite or non-positive increment, rays covering more than one turn, non-finite ranges
    limits or range_min not below range_max. Such a scan places its rays nowhere, so it means stop."""
    if n > MAX_SCAN_RAYS:
        return f"scan has {n} rays, more than {MAX_SCAN_RAYS}"
    if n == 0:
        return ""
    if not (math.isfinite(angle_min) and math.isfinite(angle_increment)):
        return "scan angle_min/angle_increment not finite"
    if angle_increment <= 0.0:
        return "scan angle_increment not positive"
    if (n - 1) * angle_increment > _FULL_TURN:
        return "scan rays cover more than one turn"
    if not (math.isfinite(range_min) and math.isfinite(range_max)):
        return "scan range_min/range_max not finite"
    if not 0.0 <= range_min < range_max:
        return "scan range_min not in [0, range_max)"
    return ""
