"""Turn a planned path into a chunk of velocity commands by rolling a unicycle model forward.

Pure pursuit: steer toward the path point a lookahead ahead of the (predicted) pose, turn in
place when that point is far off the heading, slow down toward the path's end. Each predicted
pose is checked against the latest scan's hits: the chunk stops short of a pose where the
robot's circumscribed disc would touch one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cerebra.brain.nav.context import FullScan, Pose
from cerebra.brain.policy import Action
from cerebra.common.robot import MOBILE_BASE

LOOKAHEAD_M = 0.45
LIN_MAX = 0.24            # m/s, under MOBILE_BASE.max_lin so the cerebellum's clamp leaves the ratio alone
ANG_MAX = 1.2             # rad/s
K_ANG = 2.0               # rad/s per rad of heading error
TURN_IN_PLACE_RAD = 0.6   # heading error beyond which the robot turns without moving forward
K_END = 0.8               # m/s per metre left near the path's end
MIN_LIN = 0.05
BODY_CLEAR_M = MOBILE_BASE.footprint.half_width + 0.04  # the sides; the path keeps the inflation radius

Point = tuple[float, float]


def wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


@dataclass(frozen=True)
class Obstacles:
    """Scan hits in the odometry frame."""

    xy: np.ndarray   # (n, 2)

    @classmethod
    def from_scan(cls, scan: FullScan, pose: Pose) -> Obstacles:
        hit = np.isfinite(scan.ranges)
        a = scan.angles[hit] + pose.yaw
        r = scan.ranges[hit]
        return cls(np.stack([pose.x + r * np.cos(a), pose.y + r * np.sin(a)], axis=1))

    def clearance(self, x: float, y: float) -> float:
        if self.xy.size == 0:
            return math.inf
        return float(np.min(np.hypot(self.xy[:, 0] - x, self.xy[:, 1] - y)))


def _lookahead(path: list[Point], x: float, y: float, start: int) -> tuple[int, Point]:
    """(index of the nearest path point from `start` on, the point LOOKAHEAD_M further along)."""
    d = [math.hypot(px - x, py - y) for px, py in path[start:]]
    near = start + int(np.argmin(d))
    for k in range(near, len(path)):
        if math.hypot(path[k][0] - x, path[k][1] - y) >= LOOKAHEAD_M:
            return near, path[k]
    return near, path[-1]


def command(pose: Pose, aim: Point, left_m: float) -> Action:
    """The pursuit command toward `aim`, with `left_m` of path to go."""
    err = wrap(math.atan2(aim[1] - pose.y, aim[0] - pose.x) - pose.yaw)
    ang = max(-ANG_MAX, min(ANG_MAX, K_ANG * err))
    if abs(err) > TURN_IN_PLACE_RAD:
        return Action(0.0, ang)
    lin = min(LIN_MAX, max(MIN_LIN, K_END * left_m)) * (1.0 - 0.6 * abs(err) / TURN_IN_PLACE_RAD)
    return Action(lin, ang)


def step(pose: Pose, act: Action, dt: float) -> Pose:
    yaw = pose.yaw + act.angular_z * dt / 2
    x = pose.x + act.linear_x * dt * math.cos(yaw)
    y = pose.y + act.linear_x * dt * math.sin(yaw)
    return Pose(x, y, wrap(pose.yaw + act.angular_z * dt))


def follow(path: list[Point], pose: Pose, n: int, dt: float, obstacles: Obstacles,
           end_tol_m: float = 0.08) -> list[Action]:
    """`n` commands `dt` apart that follow `path` from `pose`; zeros once the end (or a blocked pose) is reached."""
    out: list[Action] = []
    idx = 0
    for _ in range(n):
        idx, aim = _lookahead(path, pose.x, pose.y, idx)
        left = math.hypot(path[-1][0] - pose.x, path[-1][1] - pose.y)
        if left < end_tol_m:
            break
        act = command(pose, aim, left)
        nxt = step(pose, act, dt)
        if act.linear_x > 0 and obstacles.clearance(nxt.x, nxt.y) < BODY_CLEAR_M:
            act = Action(0.0, act.angular_z) if abs(act.angular_z) > 0.3 else Action(0.0, 0.0)
            nxt = step(pose, act, dt)
        out.append(act)
        pose = nxt
    return out + [Action(0.0, 0.0)] * (n - len(out))


def turn_toward(pose: Pose, point: Point, n: int, dt: float) -> list[Action]:
    """Turn in place until facing `point` (zeros after)."""
    out: list[Action] = []
    for _ in range(n):
        err = wrap(math.atan2(point[1] - pose.y, point[0] - pose.x) - pose.yaw)
        if abs(err) < 0.05:
            break
        act = Action(0.0, max(-ANG_MAX, min(ANG_MAX, K_ANG * err)))
        out.append(act)
        pose = step(pose, act, dt)
    return out + [Action(0.0, 0.0)] * (n - len(out))
