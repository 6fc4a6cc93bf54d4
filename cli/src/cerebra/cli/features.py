"""`cerebra record`'s dataset features: what one observation becomes in a LeRobotDataset frame.

observation.state holds the scan summary computed by the same code as the cerebellum's
(`cerebra.common.scan`) with the same sector widths, so a policy sees in training what the
brain is told when serving; the widths are recorded in the dataset's metadata.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from cerebra.common import scan as scan_summary
from cerebra.common.robot import MOBILE_BASE

FPS = 10
SCAN_NAMES = ["front_min_m", "left_min_m", "right_min_m", "global_min_m"]
# observation.state layouts (--state): odometry velocities + the scan summary's minima, or the minima only
# (for a brain that gets no odometry in sensor_context).
STATE_LAYOUTS = {"odom_scan": ["odom_v", "odom_omega", *SCAN_NAMES], "scan": SCAN_NAMES}
ACTION_NAMES = ["linear_x", "angular_z"]
# Wordings of the one task; each episode gets one (chosen from its seed) so a language-conditioned
# policy does not overfit a single sentence.
TASKS = [
    "go to the white cylinder",
    "drive to the white cylinder",
    "find the white cylinder and stop next to it",
    "navigate to the white cylinder",
    "move to the white cylinder",
    "head for the white cylinder",
    "approach the white cylinder",
    "go to the white target",
    "reach the white cylinder and stop",
    "get close to the white cylinder",
    "drive up to the white post",
    "go find the white cylinder",
]


class RecordError(Exception):
    """A user-facing problem (bad output dir, sim not reachable, ...): printed without a traceback."""


@dataclass(frozen=True)
class FrameFormat:
    """How observations become frames: image size, state layout, scan sector half-widths (degrees)."""

    size: tuple[int, int]  # (width, height)
    layout: str = "odom_scan"
    front_deg: float = scan_summary.FRONT_DEG
    side_deg: float = scan_summary.SIDE_DEG

    def info(self) -> dict[str, Any]:
        """The "cerebra" key of meta/info.json: what a policy trained on the data must match when serving."""
        return {"scan_front_deg": self.front_deg, "scan_side_deg": self.side_deg,
                "state_names": STATE_LAYOUTS[self.layout]}


class RecordFormat(Protocol):
    """What the recorder's session needs of a frame format (FrameFormat, arm_record.ArmFormat)."""

    @property
    def size(self) -> tuple[int, int]: ...

    def info(self) -> dict[str, Any]: ...


def scan_minima(scan: Any, front_deg: float = scan_summary.FRONT_DEG,
                side_deg: float = scan_summary.SIDE_DEG) -> tuple[float, float, float, float]:
    """(front, left, right, global) minima of a `cerebra.v1.LaserScan`; no hit -> range_max."""
    ranges = np.asarray(scan.ranges, dtype=np.float64)
    rmax = float(scan.range_max) if scan.range_max > 0 else math.inf
    default = rmax if math.isfinite(rmax) else MOBILE_BASE.range_max
    if ranges.size == 0:
        return default, default, default, default
    inc = float(scan.angle_increment or (2 * math.pi / ranges.size))
    front, left, right = scan_summary.sector_masks(ranges.size, float(scan.angle_min), inc, front_deg, side_deg)
    r, valid = scan_summary.clean_ranges(ranges, float(scan.range_min), rmax)
    glob = float(r[valid].min()) if valid.any() else default
    return (scan_summary.sector_min(r, front, default), scan_summary.sector_min(r, left, default),
            scan_summary.sector_min(r, right, default), glob)


def observation_state(obs: Any, layout: str = "odom_scan", front_deg: float = scan_summary.FRONT_DEG,
                      side_deg: float = scan_summary.SIDE_DEG) -> np.ndarray:
    """observation.state: odometry v, omega (layout odom_scan) and the scan summary's four minima (float32)."""
    minima = list(scan_minima(obs.scan, front_deg, side_deg))
    values = [obs.odom.v, obs.odom.omega, *minima] if layout == "odom_scan" else minima
    return np.array(values, dtype=np.float32)


def decode_image(jpeg: bytes, size: tuple[int, int] | None) -> np.ndarray:
    """RGB uint8 HxWx3, resized to (width, height) when asked (area interpolation)."""
    import cv2

    img = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR)
    if img is None:
        raise RecordError("the sim sent a frame that is not a JPEG")
    if size and (img.shape[1], img.shape[0]) != size:
        img = cv2.resize(img, size, interpolation=cv2.INTER_AREA)
    return np.asarray(cv2.cvtColor(img, cv2.COLOR_BGR2RGB))


def dataset_features(width: int, height: int, layout: str = "odom_scan") -> dict[str, dict[str, Any]]:
    names = STATE_LAYOUTS[layout]
    return {
        "observation.images.front": {"dtype": "image", "shape": (height, width, 3),
                                     "names": ["height", "width", "channels"]},
        "observation.state": {"dtype": "float32", "shape": (len(names),), "names": names},
        "action": {"dtype": "float32", "shape": (len(ACTION_NAMES),), "names": ACTION_NAMES},
    }


def task_for(seed: int) -> str:
    return TASKS[(seed * 7919) % len(TASKS)]


def frame(obs: Any, action: tuple[float, float], task: str, fmt: FrameFormat) -> dict[str, Any]:
    """One dataset frame: the observation and the twist sent for it."""
    return {
        "observation.images.front": decode_image(obs.frame.jpeg, fmt.size),
        "observation.state": observation_state(obs, fmt.layout, fmt.front_deg, fmt.side_deg),
        "action": np.array(action, dtype=np.float32),
        "task": task,
    }
