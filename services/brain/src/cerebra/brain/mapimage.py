"""The VLM backends' second image: a small top-down map of the episode (`VLM_MAP_IMAGE`, docs/CONTRACTS.md,
"Brain VLM upstreams").

The map is the nav brain's own (nav.context parses sensor_context version 2, nav.grid folds each
scan in at its odometry pose); this module only keeps one per episode, with the path travelled,
and draws it robot-up: the robot at the centre facing the top of the image, its left on the
image's left, as in the camera image. Colours: white free, black occupied, grey unknown, blue
the path travelled, a red disc (the robot's footprint) with a red line toward its heading.
"""

from __future__ import annotations

import base64
import math
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np

from cerebra.brain.nav import context
from cerebra.brain.nav.grid import OccupancyMap
from cerebra.brain.policy import ConfigError
from cerebra.brain.upstream.settings import MapImageSettings, load_checks
from cerebra.common.robot import MOBILE_BASE

FREE_BGR = (255, 255, 255)
OCCUPIED_BGR = (0, 0, 0)
UNKNOWN_BGR = (128, 128, 128)
TRAIL_BGR = (255, 0, 0)       # blue
ROBOT_BGR = (0, 0, 255)       # red
_GREY_OF = {0: OCCUPIED_BGR, 255: FREE_BGR, 128: UNKNOWN_BGR}   # OccupancyMap.image() values
TRAIL_STEP_M = 0.02           # a pose this far from the last trail point extends the trail
MAX_TRAIL = 4000              # beyond this the trail keeps every other point


@dataclass(frozen=True)
class View:
    """What the image covers: `px` pixels square, `span_m` metres across, centred on the robot."""

    px: int
    span_m: float

    @property
    def m_per_px(self) -> float:
        return self.span_m / self.px

    def to_pixels(self, pose: context.Pose, xy: np.ndarray) -> np.ndarray:
        """Odometry-frame points (N x 2) as image coordinates (N x 2: column, row; pixel centres are
        integers, as OpenCV draws), robot-up."""
        dx, dy = xy[:, 0] - pose.x, xy[:, 1] - pose.y
        c, s = math.cos(pose.yaw), math.sin(pose.yaw)
        ahead, left = c * dx + s * dy, -s * dx + c * dy
        centre = self.px / 2 - 0.5
        return np.stack([centre - left / self.m_per_px, centre - ahead / self.m_per_px], axis=1)

    def to_world(self, pose: context.Pose) -> tuple[np.ndarray, np.ndarray]:
        """The odometry-frame x and y of every pixel centre (px x px each)."""
        idx = np.arange(self.px, dtype=np.float64) + 0.5 - self.px / 2
        left = -idx[None, :] * self.m_per_px      # columns: image left = robot left
        ahead = -idx[:, None] * self.m_per_px     # rows: image top = ahead
        c, s = math.cos(pose.yaw), math.sin(pose.yaw)
        return pose.x + c * ahead - s * left, pose.y + s * ahead + c * left


def prompt_text(view: View) -> str:
    """What the prompt says about the second image."""
    return (f"The first image is the robot's front camera. The second image is a top-down map of what the "
            f"robot's lidar has seen this episode, {view.span_m:g} m across ({view.m_per_px * 100:.1f} cm per "
            "pixel), drawn robot-up: the robot is the red disc at the centre, facing the top of the image "
            "(the red line), so the image's left is the robot's left. Black = wall or obstacle, white = free "
            "floor, grey = not seen yet, blue line = the path driven so far. Use it to keep clear of walls the camera "
            "does not show and, when the target is not in view, to head for places not seen yet.")


def sample(grid: OccupancyMap, pose: context.Pose, view: View) -> np.ndarray:
    """The grid's grey image (0 occupied, 255 free, 128 unknown) seen through `view`; outside = unknown."""
    xs, ys = view.to_world(pose)
    cols = ((xs - grid.origin_x) / grid.resolution - 0.5).astype(np.float32)
    rows = ((ys - grid.origin_y) / grid.resolution - 0.5).astype(np.float32)
    out: np.ndarray = cv2.remap(grid.image(), cols, rows, cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT,
                                borderValue=128)
    return out


def render(grid: OccupancyMap, trail: list[tuple[float, float]], pose: context.Pose, view: View) -> np.ndarray:
    """The map image (BGR, px x px): cells, the path travelled, the robot and its heading."""
    grey = sample(grid, pose, view)
    img = np.empty((*grey.shape, 3), np.uint8)
    for value, bgr in _GREY_OF.items():
        img[grey == value] = bgr
    if len(trail) > 1:
        pts = np.round(view.to_pixels(pose, np.asarray(trail, np.float64))).astype(np.int32)
        cv2.polylines(img, [pts.reshape(-1, 1, 2)], False, TRAIL_BGR, 1, cv2.LINE_8)
    centre = view.px // 2
    radius = max(2, round(MOBILE_BASE.robot_radius / view.m_per_px))
    cv2.circle(img, (centre, centre), radius, ROBOT_BGR, -1, cv2.LINE_8)
    cv2.line(img, (centre, centre), (centre, max(0, centre - 2 * radius)), ROBOT_BGR, 1, cv2.LINE_8)
    return img


def png_b64(img: np.ndarray) -> str:
    ok, buf = cv2.imencode(".png", img, [cv2.IMWRITE_PNG_COMPRESSION, 6])
    if not ok:
        raise RuntimeError("PNG encoding failed")
    return base64.b64encode(buf.tobytes()).decode("ascii")


def probe_png_b64(view: View) -> str:
    """A map image of nothing seen yet (the robot alone), for the upstream's start-up check."""
    origin = context.Pose(0.0, 0.0, 0.0)
    return png_b64(render(OccupancyMap.around(0.0, 0.0), [], origin, view))


@dataclass
class EpisodeMap:
    """The map of one episode and the path travelled. Cleared by reset() (POST /reset) and when the
    instruction changes. Not thread-safe: the VLM backends serve one request at a time."""

    view: View
    grid: OccupancyMap | None = None
    trail: list[tuple[float, float]] = field(default_factory=list)
    instruction: str = ""

    def reset(self) -> None:
        self.grid = None
        self.trail = []

    def update(self, instruction: str, sensor_context: dict[str, Any] | None) -> np.ndarray | None:
        """Fold the request's scan in; the map image (BGR), or None without sensor_context version 2."""
        if instruction != self.instruction:
            self.reset()
            self.instruction = instruction
        nav = context.parse(sensor_context)
        if nav is None:
            return None
        if self.grid is None:
            self.grid = OccupancyMap.around(nav.pose.x, nav.pose.y)
        self.grid.integrate(nav.scan, nav.pose)
        self._extend_trail(nav.pose)
        return render(self.grid, self.trail, nav.pose, self.view)

    def _extend_trail(self, pose: context.Pose) -> None:
        here = (pose.x, pose.y)
        if self.trail and math.dist(self.trail[-1], here) < TRAIL_STEP_M:
            return
        self.trail.append(here)
        if len(self.trail) > MAX_TRAIL:
            self.trail = self.trail[:-1:2] + [here]

    def health(self) -> dict[str, object]:
        return {"px": self.view.px, "span_m": self.view.span_m, "orientation": "robot-up"}


def episode_map(workers: int) -> EpisodeMap | None:
    """The backend's EpisodeMap when VLM_MAP_IMAGE is on, else None; ConfigError for several workers
    (the map is episode state in one process) or a bad setting."""
    cfg = load_checks(MapImageSettings, "VLM_")
    if not cfg.map_image:
        return None
    if workers > 1:
        raise ConfigError(f"BRAIN_WORKERS (--workers) = {workers} with VLM_MAP_IMAGE=true: the map image is "
                          "episode state kept in one server process; use one worker or VLM_MAP_IMAGE=false")
    return EpisodeMap(View(cfg.map_image_px, cfg.map_image_m))
