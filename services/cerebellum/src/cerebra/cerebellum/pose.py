"""The robot's odometry pose (the sim's odometry frame, never ground truth) and the frame changes it gives."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray


@dataclass(frozen=True)
class Pose:
    """Odometry pose: position (m), heading (rad) and the sim time it was taken at (s)."""

    x: float
    y: float
    yaw: float
    stamp: float = 0.0

    @property
    def finite(self) -> bool:
        return all(math.isfinite(v) for v in (self.x, self.y, self.yaw, self.stamp))

    def to_world(self, pts: NDArray[np.float64]) -> NDArray[np.float64]:
        """(K, 2) robot-frame points -> odometry frame."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        out = np.empty_like(pts)
        out[:, 0] = self.x + c * pts[:, 0] - s * pts[:, 1]
        out[:, 1] = self.y + s * pts[:, 0] + c * pts[:, 1]
        return out

    def vec_to_robot(self, vx: NDArray[np.float64], vy: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Odometry-frame vectors (velocities) -> robot frame (rotation only)."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        return c * vx + s * vy, -s * vx + c * vy

    def context(self) -> dict[str, float]:
        """The `sensor_context.pose` object of a brain request (docs/CONTRACTS.md)."""
        return {"x": round(self.x, 4), "y": round(self.y, 4), "yaw": round(self.yaw, 4), "stamp": round(self.stamp, 4)}
