"""The geometry the arm's safety layer predicts with, pure: frames, turns, the tool's extent, the supports.

Orientations are robosuite's unit quaternions (x, y, z, w); rotations are world-frame axis-angles, as
the OSC_POSE controller reads its rotation delta. The tool (hand and fingers) is a list of boxes in
the tool frame: the axes of the state's eef quaternion, origin at the grip site, z the approach
axis (straight down when upright).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence

from cerebra.common.arm import Box

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]
Frame = tuple[Vec3, Vec3, Vec3]
UPRIGHT: Frame = ((1.0, 0.0, 0.0), (0.0, -1.0, 0.0), (0.0, 0.0, -1.0))   # robosuite's gripper pointing down


def approach_axis(q: Quat) -> Vec3:
    """The eef frame's z axis in the world: straight down = (0, 0, -1)."""
    x, y, z, w = q
    return (2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y))


def frame(q: Quat) -> Frame:
    """The eef frame's x, y, z axes in the world."""
    x, y, z, w = q
    n = x * x + y * y + z * z + w * w
    if not math.isfinite(n) or n < 1e-12:
        raise ValueError("not a rotation: the quaternion is zero or not finite")
    if abs(n - 1.0) > 1e-6:
        s = 1.0 / math.sqrt(n)
        x, y, z, w = x * s, y * s, z * s, w * s
    return ((1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y)),
            (2 * (x * y - w * z), 1 - 2 * (x * x + z * z), 2 * (y * z + w * x)),
            approach_axis((x, y, z, w)))


def rotate(v: Vec3, rx: float, ry: float, rz: float) -> Vec3:
    """v turned by the world-frame axis-angle (rx, ry, rz) (Rodrigues)."""
    angle = math.sqrt(rx * rx + ry * ry + rz * rz)
    if angle < 1e-12:
        return v
    k = (rx / angle, ry / angle, rz / angle)
    c, s = math.cos(angle), math.sin(angle)
    dot = k[0] * v[0] + k[1] * v[1] + k[2] * v[2]
    cross = (k[1] * v[2] - k[2] * v[1], k[2] * v[0] - k[0] * v[2], k[0] * v[1] - k[1] * v[0])
    return (v[0] * c + cross[0] * s + k[0] * dot * (1 - c), v[1] * c + cross[1] * s + k[1] * dot * (1 - c),
            v[2] * c + cross[2] * s + k[2] * dot * (1 - c))


def turned(f: Frame, rx: float, ry: float, rz: float) -> Frame:
    """The frame turned by the world-frame axis-angle (rx, ry, rz)."""
    return (rotate(f[0], rx, ry, rz), rotate(f[1], rx, ry, rz), rotate(f[2], rx, ry, rz))


def tilt(f: Frame) -> float:
    """Angle of the approach axis from straight down, radians."""
    a = f[2]
    return math.acos(min(1.0, max(-1.0, -a[2] / max(math.hypot(*a), 1e-12))))


def yaw(f: Frame) -> float:
    """Heading of the frame's x axis in the world's xy plane (well defined while the hand is near upright)."""
    return math.atan2(f[0][1], f[0][0])


def wrap(a: float) -> float:
    """An angle in [-pi, pi)."""
    return (a + math.pi) % (2 * math.pi) - math.pi


def uprighting(f: Frame, most_rad: float) -> tuple[float, float]:
    """The world-frame roll and pitch (rx, ry) that turn the approach axis toward straight down by at
    most `most_rad`: about the horizontal axis a x down."""
    a = f[2]
    kx, ky = -a[1], a[0]        # a x (0, 0, -1)
    norm = math.hypot(kx, ky)
    if norm < 1e-9:
        return 0.0, 0.0
    angle = min(tilt(f), most_rad)
    return kx / norm * angle, ky / norm * angle


def extent(boxes: Iterable[Box], f: Frame) -> tuple[Vec3, Vec3]:
    """The world-frame box (as offsets from the grip site) that bounds tool boxes given in the grip site's
    frame, with the site's axes `f`."""
    lo, hi = [math.inf] * 3, [-math.inf] * 3
    for b in boxes:
        for j in range(3):
            lo[j] = min(lo[j], sum(min(b.low[k] * f[k][j], b.high[k] * f[k][j]) for k in range(3)))
            hi[j] = max(hi[j], sum(max(b.low[k] * f[k][j], b.high[k] * f[k][j]) for k in range(3)))
    return (lo[0], lo[1], lo[2]), (hi[0], hi[1], hi[2])


def top_under(supports: Iterable[Box], x0: float, x1: float, y0: float, y1: float) -> float:
    """The highest support top whose footprint overlaps the rectangle [x0, x1] x [y0, y1] (-inf: none)."""
    top = -math.inf
    for s in supports:
        if s.low[0] <= x1 and s.high[0] >= x0 and s.low[1] <= y1 and s.high[1] >= y0 and s.high[2] > top:
            top = s.high[2]
    return top


def lowest_site_z(parts: Iterable[tuple[tuple[Box, ...], float]], supports: Sequence[Box], f: Frame,
                  x0: float, x1: float, y0: float, y1: float, margin_m: float, side_margin_m: float,
                  extent_of: Callable[[tuple[Box, ...], Frame], tuple[Vec3, Vec3]] = extent) -> float:
    """The lowest grip-site height at which every tool part (its boxes and its extra clearance), with site
    axes `f`, clears by `margin_m` the supports within `side_margin_m` of its footprint while the site
    sweeps over [x0, x1] x [y0, y1]."""
    need = -math.inf
    for boxes, clearance_m in parts:
        lo, hi = extent_of(boxes, f)
        m = side_margin_m
        top = top_under(supports, x0 + lo[0] - m, x1 + hi[0] + m, y0 + lo[1] - m, y1 + hi[1] + m)
        need = max(need, top + margin_m + clearance_m - lo[2])
    return need
