"""The embedded default brain: instruction keywords plus a visual servo toward the white cylinder.

Geometry instead of magic numbers: with a pinhole camera of focal length f
(pixels), a cylinder of radius r at distance d from the camera appears
2*f*r/d pixels wide, so d = 2*f*r / width. The servo turns toward the target's
bearing, drives at a speed proportional to the distance still to go, and stops
inside the reach window (robot centre to cylinder surface <= MOBILE_BASE.reach_m,
but not closer than the cerebellum's hard avoid, MOBILE_BASE.hard_avoid_m). When the
request carries a lidar summary and the target is straight ahead, the front range refines the
distance. Obstacles in the sim are strongly saturated (blue, moving ones red)
while walls, floor and sky are not, so the lowest obstacle pixel of each image
column gives its floor contact point (flat floor, level camera); when the
robot-wide corridor toward the target holds such a point, the servo steers
for the nearest free heading while still moving forward. An obstacle the lidar
sees much nearer than the target makes it turn toward the more open side.
"""

from __future__ import annotations

import math
from typing import Any

import cv2
import numpy as np

from cerebra.brain import keywords, vision
from cerebra.brain.policy import Action, Inference, Observation, finite
from cerebra.brain.settings import BrainSettings
from cerebra.common.robot import MOBILE_BASE

# Camera and target geometry (the sim's TurtleBot3-like robot, CONTRACTS.md).
CAMERA_VFOV_DEG = 48.0   # vertical field of view of the front camera (MuJoCo fovy); 61.4 deg horizontal at 4:3
CAMERA_X_M = 0.079       # camera ahead of the robot centre (front of the body is at x = 0.077 m)
CAMERA_Z_M = 0.08        # camera height above the floor
TARGET_RADIUS_M = 0.10
# Control.
# Wanted robot-centre-to-surface distance at rest: inside the reach, clear of the hard avoid.
STOP_DIST_M = MOBILE_BASE.hard_avoid_m + 0.07
STOP_TOL_M = 0.04        # stop when within this of STOP_DIST_M or closer
MAX_LIN = 0.22           # m/s, below MOBILE_BASE.max_lin so the cerebellum's clamp never distorts the ratio
MIN_LIN = 0.04
K_LIN = 0.35             # m/s per metre still to go
K_ANG = 1.6              # rad/s per rad of bearing
MAX_ANG = 0.8
ALIGN_RAD = 0.35         # beyond this bearing, turn first (no forward motion)
SEARCH_ANG = 0.6
DARK_ANG = 0.8           # dark centre -> turn in place
OBSTACLE_NEAR_M = 0.6    # front range that counts as "something in the way"
# Going round obstacles seen in the image.
OBSTACLE_SAT_MIN = 110   # HSV saturation of obstacle paint; walls, floor and sky stay below ~90
OBSTACLE_VAL_MIN = 35
OBSTACLE_HSV_LOW = np.array([0, OBSTACLE_SAT_MIN, OBSTACLE_VAL_MIN], np.uint8)
OBSTACLE_HSV_HIGH = np.array([180, 255, 255], np.uint8)
CORRIDOR_HALF_W_M = MOBILE_BASE.footprint.half_width + 0.05  # robot half width plus margin
LOOKAHEAD_M = 1.3
GAP_TURN_LIN = 0.06      # creep forward while turning toward a gap
ARRIVED = ": arrived, stop"   # the servo's note when the target is at the stop distance, straight ahead


def focal_px(img_h: int) -> float:
    """Focal length in pixels of the analysed image (square pixels, so the vertical FOV fixes it)."""
    return (img_h / 2) / math.tan(math.radians(CAMERA_VFOV_DEG) / 2)


def estimate(t: vision.Target) -> tuple[float, float]:
    """(bearing rad, positive = target to the left; robot-centre-to-surface distance m)."""
    f = focal_px(t.img_h)
    bearing = -math.atan2(t.cx - t.img_w / 2, f)
    # The apparent width of a cylinder is its tangent-to-tangent extent: 2*asin(r/d) of view angle.
    half_angle = math.atan2(max(t.width, 1.0) / 2, f)
    d_axis_cam = TARGET_RADIUS_M / max(math.sin(half_angle), 1e-6)
    return bearing, d_axis_cam + CAMERA_X_M - TARGET_RADIUS_M


def obstacle_points(img: np.ndarray, hsv: np.ndarray | None = None) -> np.ndarray:
    """Floor contact points (x forward, y left; robot frame, m) of the nearest obstacle in each image column.
    `hsv`: the whole frame already converted, if at hand."""
    h, w = img.shape[:2]
    f, cy = focal_px(h), h / 2
    first_row = int(cy) + 1
    hsv = cv2.cvtColor(img[first_row:], cv2.COLOR_BGR2HSV) if hsv is None else hsv[first_row:]
    mask = cv2.inRange(hsv, OBSTACLE_HSV_LOW, OBSTACLE_HSV_HIGH) > 0
    cols = np.flatnonzero(mask.any(axis=0))
    if cols.size == 0:
        return np.zeros((0, 2))
    lowest = mask.shape[0] - 1 - np.argmax(mask[::-1, cols], axis=0)  # lowest obstacle pixel per column
    rows = lowest + first_row + 0.5
    depth = CAMERA_Z_M * f / np.maximum(rows - cy, 0.5)
    angle = -np.arctan2(cols + 0.5 - w / 2, f)
    keep = depth < 3.0
    return np.stack([depth[keep] + CAMERA_X_M, (depth * np.tan(angle))[keep]], axis=1)


def corridor_free(points: np.ndarray, heading: float, length: float) -> bool:
    """True when no point lies in the robot-wide corridor of `length` along `heading`."""
    c, s = math.cos(heading), math.sin(heading)
    along = c * points[:, 0] + s * points[:, 1]
    across = -s * points[:, 0] + c * points[:, 1]
    return not np.any((np.abs(across) < CORRIDOR_HALF_W_M) & (along > 0) & (along < length))


def approach_speed(dist: float, bearing: float) -> float:
    lin = max(MIN_LIN, min(MAX_LIN, K_LIN * (dist - STOP_DIST_M)))
    return lin * (1.0 - abs(bearing) / ALIGN_RAD * 0.5)


def arrived(why: str) -> str | None:
    """The task contract's done reason for a servo note: the target seen at the stop distance, straight
    ahead (one frame says so; the rule brain can tell nothing else), else None."""
    return "target reached: " + why.removesuffix(ARRIVED) if why.endswith(ARRIVED) else None


class RulePolicy:
    backend = "rule"
    model = "rule:visual-servo"
    device = "cpu"
    decode_width = 160     # the servo works on a 160-px-wide image (320x240 decoded at half size)
    concurrent = True
    stateless = True       # the answer depends on the request only: several server processes may serve it

    def __init__(self, settings: BrainSettings) -> None:
        self.max_lin, self.max_ang = settings.max_lin, settings.max_ang
        self.chunk, self.chunk_dt = settings.rule_chunk, settings.rule_chunk_dt_s

    def _answer(self, act: Action, why: str) -> Inference:
        """One action, or the same action as a short plan: the cerebellum plays it tick by tick and asks
        again when half of it is left, so the servo runs at ~1/(chunk*dt/2) Hz whatever the brain rate."""
        act = act.clamped(self.max_lin, self.max_ang)
        if self.chunk == 1:
            return Inference([act], raw=why)
        return Inference([act] * self.chunk, raw=why, action_dt_s=self.chunk_dt)

    def load(self) -> None:
        pass

    def reset(self) -> None:
        pass

    def health(self) -> dict[str, Any]:
        return {"camera_vfov_deg": CAMERA_VFOV_DEG, "stop_dist_m": STOP_DIST_M, "chunk": self.chunk,
                "chunk_dt_s": self.chunk_dt}

    def infer(self, obs: Observation) -> Inference:
        kw = keywords.keyword_action(obs.instruction)
        if kw is not None:
            name, act = kw
            return self._answer(act, f"keyword {name}")
        act, why = self.servo(obs)
        out = self._answer(act, why)
        out.done = arrived(why)
        return out

    def servo(self, obs: Observation) -> tuple[Action, str]:
        img = obs.image_bgr
        assert img is not None
        hsv = cv2.cvtColor(img, cv2.COLOR_BGR2HSV)   # shared by the target and the obstacle tests
        target = vision.find_cylinder(img, hsv)
        side = keywords.search_side(obs.instruction)
        if target is None:
            if vision.is_dark(img):
                return Action(0.0, DARK_ANG * side), "dark image: turn"
            return Action(0.0, SEARCH_ANG * side), "no target: search"
        bearing, dist = estimate(target)
        scan = obs.scan or {}
        front = finite(scan.get("front_min_m"))
        note = f"target bearing={bearing:+.2f}rad dist~{dist:.2f}m w={target.width_frac:.2f}"
        if dist > STOP_DIST_M + STOP_TOL_M + 0.05:
            gap = self.steer_to_gap(img, bearing, dist, front, hsv)
            if gap is not None:
                return gap[0], note + gap[1]
        if front is not None and abs(bearing) < math.radians(12):
            if front < dist - 0.3 and front < OBSTACLE_NEAR_M:
                # Something much nearer than the target blocks the way: go round toward the open side.
                left, right = finite(scan.get("left_min_m")) or 0.0, finite(scan.get("right_min_m")) or 0.0
                turn = MAX_ANG if left >= right else -MAX_ANG
                return Action(0.0, turn), note + f" obstacle ahead {front:.2f}m: go round"
            if abs(front - dist) < 0.3:
                dist = front  # the lidar sees the target itself: trust its range
                note += f" lidar={front:.2f}m"
        ang = max(-MAX_ANG, min(MAX_ANG, K_ANG * bearing))
        if dist <= STOP_DIST_M + STOP_TOL_M:
            if abs(bearing) < math.radians(10):
                return Action(0.0, 0.0), note + ARRIVED
            return Action(0.0, ang), note + ": close, align"
        if abs(bearing) > ALIGN_RAD:
            return Action(0.0, ang), note + ": turn to target"
        return Action(approach_speed(dist, bearing), ang), note + ": approach"

    @staticmethod
    def steer_to_gap(img: np.ndarray, bearing: float, dist: float, front: float | None,
                     hsv: np.ndarray | None = None) -> tuple[Action, str] | None:
        """When an obstacle seen in the image blocks the way to the target, head for the nearest free heading."""
        points = obstacle_points(img, hsv)
        length = min(dist + 0.1, LOOKAHEAD_M)
        if points.size == 0 or corridor_free(points, bearing, length):
            return None
        half_fov = math.atan2(img.shape[1] / 2, focal_px(img.shape[0]))
        for k in range(1, 40):
            for sign in (1, -1):
                heading = bearing + sign * math.radians(2 * k)
                if abs(heading) > half_fov - 0.08 or not corridor_free(points, heading, length):
                    continue
                ang = max(-MAX_ANG, min(MAX_ANG, K_ANG * heading))
                if abs(heading) > ALIGN_RAD:
                    creep = GAP_TURN_LIN if front is None or front > 0.45 else 0.0
                    return Action(creep, ang), f": blocked, turn to gap {heading:+.2f}rad"
                return Action(approach_speed(dist, heading), ang), f": blocked, approach gap {heading:+.2f}rad"
        return None  # no free heading in view: the lidar rule and plain turning take over
