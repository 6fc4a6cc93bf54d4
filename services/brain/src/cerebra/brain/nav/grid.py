"""An occupancy grid of one episode, built from the robot's own scans at its odometry poses.

Log-odds per cell: each sweep lowers the cells its rays cross (free) and raises the cells they
end in (hit); clamping keeps the map able to forget a moving obstacle within a few sweeps.
Row 0 is the lowest y (the origin corner), as in the debug map of docs/CONTRACTS.md.
"""

from __future__ import annotations

import base64
import math
from dataclasses import dataclass, field

import cv2
import numpy as np

from cerebra.brain.nav.context import FullScan, Pose

RESOLUTION_M = 0.05
SIZE_M = 10.0          # square map centred on the episode's first pose (an arena up to 4.5 m across)
HIT = 0.9
MISS = -0.45
CLAMP = 2.5
OCCUPIED_ABOVE = 0.6   # log-odds
FREE_BELOW = -0.3
NO_HIT_FRACTION = 0.95  # a ray without a hit clears up to this share of range_max

Cell = tuple[int, int]  # (row, col)


@dataclass
class OccupancyMap:
    origin_x: float
    origin_y: float
    resolution: float
    width: int
    height: int
    logodds: np.ndarray = field(init=False)
    viewed: np.ndarray = field(init=False)   # cells the camera has looked at (nav/unseen.py)

    def __post_init__(self) -> None:
        self.logodds = np.zeros((self.height, self.width), np.float32)
        self.viewed = np.zeros((self.height, self.width), bool)

    @classmethod
    def around(cls, x: float, y: float, size_m: float = SIZE_M, resolution: float = RESOLUTION_M) -> OccupancyMap:
        n = int(round(size_m / resolution))
        return cls(x - size_m / 2, y - size_m / 2, resolution, n, n)

    # -- coordinates ------------------------------------------------------------------------
    def cell(self, x: float, y: float) -> Cell:
        return int(math.floor((y - self.origin_y) / self.resolution)), int(math.floor((x - self.origin_x) / self.resolution))

    def centre(self, c: Cell) -> tuple[float, float]:
        return self.origin_x + (c[1] + 0.5) * self.resolution, self.origin_y + (c[0] + 0.5) * self.resolution

    def inside(self, c: Cell) -> bool:
        return 0 <= c[0] < self.height and 0 <= c[1] < self.width

    def _flat(self, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
        """Flat cell indices of points, -1 outside the map."""
        cols = np.floor((xs - self.origin_x) / self.resolution).astype(np.int64)
        rows = np.floor((ys - self.origin_y) / self.resolution).astype(np.int64)
        ok = (cols >= 0) & (cols < self.width) & (rows >= 0) & (rows < self.height)
        return np.where(ok, rows * self.width + cols, -1)

    # -- update -----------------------------------------------------------------------------
    def integrate(self, scan: FullScan, pose: Pose) -> None:
        """Fold one sweep taken at `pose` into the map."""
        ang = scan.angles + pose.yaw
        hit = np.isfinite(scan.ranges)
        reach = np.where(hit, scan.ranges, scan.range_max * NO_HIT_FRACTION)
        step = self.resolution / 2
        d = np.arange(0.0, float(reach.max()), step)
        along = d[None, :] < (reach[:, None] - self.resolution * 0.75)
        ray, k = np.nonzero(along)   # only the points short of each ray's end
        crossed = np.zeros(self.logodds.size, bool)
        crossed[self._flat(pose.x + np.cos(ang)[ray] * d[k], pose.y + np.sin(ang)[ray] * d[k])] = True
        ends = self._flat(pose.x + np.cos(ang[hit]) * reach[hit], pose.y + np.sin(ang[hit]) * reach[hit])
        ended = np.zeros(self.logodds.size, bool)
        ended[ends] = True
        crossed[-1] = ended[-1] = False   # index -1 stands for points outside the map
        flat = self.logodds.reshape(-1)
        flat[crossed & ~ended] += MISS
        flat[ended] += HIT
        np.clip(self.logodds, -CLAMP, CLAMP, out=self.logodds)

    def mark_viewed(self, scan: FullScan, pose: Pose, half_fov: float, view_m: float) -> None:
        """Mark what the camera saw with this sweep: along each ray within `half_fov` of straight ahead,
        the cells up to just past its hit, at most `view_m` away."""
        rel = (scan.angles + math.pi) % (2 * math.pi) - math.pi
        ahead = np.abs(rel) <= half_fov
        ranges = scan.ranges[ahead]
        reach = np.minimum(np.where(np.isfinite(ranges), ranges + self.resolution, view_m), view_m)
        ang = scan.angles[ahead] + pose.yaw
        d = np.arange(0.0, view_m + self.resolution, self.resolution / 2)
        along = d[None, :] <= reach[:, None]
        xs = pose.x + np.cos(ang)[:, None] * d[None, :]
        ys = pose.y + np.sin(ang)[:, None] * d[None, :]
        idx = self._flat(xs[along], ys[along])
        self.viewed.reshape(-1)[idx[idx >= 0]] = True

    def mark_disc_viewed(self, x: float, y: float, radius_m: float) -> None:
        rows, cols = np.ogrid[:self.height, :self.width]
        r, c = self.cell(x, y)
        self.viewed[np.hypot(rows - r, cols - c) <= radius_m / self.resolution] = True

    # -- views ------------------------------------------------------------------------------
    @property
    def occupied(self) -> np.ndarray:
        return self.logodds > OCCUPIED_ABOVE

    @property
    def free(self) -> np.ndarray:
        return self.logodds < FREE_BELOW

    @property
    def unknown(self) -> np.ndarray:
        return ~(self.occupied | self.free)

    def clearance(self) -> np.ndarray:
        """Metres from each cell centre to the nearest occupied cell (the map edge counts as one)."""
        src = np.where(self.occupied, 0, 255).astype(np.uint8)
        src[0, :] = src[-1, :] = 0
        src[:, 0] = src[:, -1] = 0
        dist = cv2.distanceTransform(src, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
        return np.maximum(dist - 0.5, 0.0).astype(np.float32) * self.resolution

    def image(self) -> np.ndarray:
        """8-bit grey: 0 occupied, 255 free, 128 unknown; row 0 = lowest y."""
        img = np.full(self.logodds.shape, 128, np.uint8)
        img[self.free] = 255
        img[self.occupied] = 0
        return img

    def png_b64(self) -> str:
        ok, png = cv2.imencode(".png", self.image(), [cv2.IMWRITE_PNG_COMPRESSION, 1])
        if not ok:
            raise RuntimeError("PNG encoding failed")
        return base64.b64encode(png.tobytes()).decode("ascii")

    def meta(self) -> dict[str, float | int]:
        return {"origin_x": self.origin_x, "origin_y": self.origin_y, "resolution": self.resolution,
                "width": self.width, "height": self.height}
