"""Where the target is, remembered in the odometry frame once the camera has seen it.

Bearing from the camera detection, range from the scan at that bearing when the lidar agrees
with the image's size estimate (something else may stand in front at the lidar's height),
else the image estimate. Sightings are averaged, nearer ones weighing more.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from cerebra.brain.backends.rule import TARGET_RADIUS_M
from cerebra.brain.nav.context import FullScan, Pose

MAX_SIGHTING_M = 3.5      # image range estimates beyond this are too coarse to keep
AGREE_M = 0.35            # lidar and image estimates this close: trust the lidar


@dataclass(frozen=True)
class Sighting:
    x: float
    y: float
    dist: float   # robot centre to the cylinder surface when seen, m


def locate(pose: Pose, scan: FullScan, bearing: float, image_dist: float) -> Sighting | None:
    """The cylinder's centre from one detection (bearing rad, image distance estimate m)."""
    lidar = scan.range_at(bearing)
    dist = lidar if abs(lidar - image_dist) < max(AGREE_M, 0.25 * image_dist) else image_dist
    if dist > MAX_SIGHTING_M:
        return None
    a = pose.yaw + bearing
    r = dist + TARGET_RADIUS_M
    return Sighting(pose.x + r * math.cos(a), pose.y + r * math.sin(a), dist)


class TargetMemory:
    def __init__(self) -> None:
        self._sx = self._sy = self._w = 0.0

    def add(self, s: Sighting) -> None:
        w = 1.0 / max(s.dist, 0.3)
        self._sx += w * s.x
        self._sy += w * s.y
        self._w += w

    @property
    def position(self) -> tuple[float, float] | None:
        return (self._sx / self._w, self._sy / self._w) if self._w > 0 else None
