"""The arm's envelope, pure: the limits for one scene (from the spec, the Panda's facts and the sim's
scene), the checks that make a scene guardable, and the predicates on a predicted state that the safety
layer (armsafety.py) keeps true.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache

from cerebra.common.arm import ARM, ArmSpec, Box, Scene
from cerebra.common.armgeometry import UPRIGHT, Frame, Vec3, extent, lowest_site_z

POSITION_NAMES = ("dx", "dy", "dz")
ROTATION_NAMES = ("dax", "day", "daz")


class SceneError(ValueError):
    """A scene the layer cannot guard (the message names what is wrong)."""


@dataclass(frozen=True)
class Part:
    """A piece of the tool: boxes in the tool frame, kept `clearance_m` above the supports' margin."""

    boxes: tuple[Box, ...]
    clearance_m: float


@dataclass(frozen=True)
class ArmLimits:
    """The envelope, in the spec's action order, for one scene."""

    low: tuple[float, ...]
    high: tuple[float, ...]
    rate_cap: tuple[float, ...]
    pos_axes: tuple[int, int, int]          # action indices of dx, dy, dz
    rot_axes: tuple[int, int, int] | None   # ... of dax, day, daz (None: the spec has no rotation)
    osc_scale_m: float
    osc_rot_scale_rad: float
    max_tilt_rad: float
    max_yaw_rad: float
    max_turn: float
    max_turn_near_face: float
    wall_band_m: float
    parts: tuple[Part, ...]
    supports: tuple[Box, ...]
    support_margin_m: float
    support_side_margin_m: float
    box_low: Vec3                           # where the predicted grip site may go
    box_high: Vec3
    shoulder: Vec3
    reach_m: float
    recover_rate: float
    backoff_dz: float
    backoff_steps: int

    @property
    def zero(self) -> tuple[float, ...]:
        return (0.0,) * len(self.low)


def arm_limits(names: Sequence[str], low: Sequence[float], high: Sequence[float], scene: Scene,
               arm: ArmSpec = ARM) -> ArmLimits:
    """The envelope for a spec's action names and bounds in a scene. ValueError when the spec lacks a
    position dimension; SceneError when the scene cannot be guarded."""
    check_action_names(names)
    check_scene(scene)
    default_cap = min(arm.rate_cap)
    caps = tuple(arm.rate_cap[arm.action_names.index(n)] if n in arm.action_names else default_cap for n in names)
    m, ws = arm.workspace_margin_m, scene.workspace
    axes = (names.index("dx"), names.index("dy"), names.index("dz"))
    rot = (names.index("dax"), names.index("day"), names.index("daz")) if all(n in names for n in ROTATION_NAMES) \
        else None
    box_low = (ws.low[0] + m, ws.low[1] + m, ws.low[2] + arm.table_margin_m)
    box_high = (ws.high[0] - m, ws.high[1] - m, ws.high[2] - m)
    if not all(lo < hi for lo, hi in zip(box_low, box_high, strict=True)):
        raise SceneError(f"workspace {ws.low}..{ws.high} is empty once shrunk by its {m} m margin")
    b = scene.robot_base
    parts = tuple(Part(boxes, clearance) for boxes, clearance in arm.tool_parts)
    lim = ArmLimits(tuple(low), tuple(high), caps, axes, rot, arm.osc_pos_scale_m, arm.osc_rot_scale_rad,
                    arm.max_tilt_rad, arm.max_yaw_rad, arm.max_turn, arm.max_turn_near_face, arm.wall_band_m, parts, scene.supports, arm.support_margin_m,
                    arm.support_side_margin_m, box_low, box_high, (b[0], b[1], b[2] + arm.shoulder_height_m), arm.reach_m, arm.recover_rate,
                    arm.backoff_dz, arm.backoff_steps)
    highest = max(scene.supports, key=lambda s: s.high[2])
    if min_site_z(lim, UPRIGHT, highest.low[0], highest.high[0], highest.low[1], highest.high[1]) \
            > box_high[2]:
        raise SceneError(f"support {highest.name!r} (top {highest.high[2]:.3f} m) reaches above the workspace's "
                         f"top ({box_high[2]:.3f} m): the hand cannot pass over it")
    return lim


def check_action_names(names: Sequence[str]) -> None:
    """ValueError when the spec lacks a position dimension (the workspace cannot be kept without it)."""
    missing = [n for n in POSITION_NAMES if n not in names]
    if missing:
        raise ValueError(f"the action spec lacks {', '.join(missing)}: cannot keep the workspace")


def check_scene(scene: Scene) -> None:
    """SceneError naming the first support or box that is not a finite, non-empty box."""
    if not scene.supports:
        raise SceneError("the scene has no supports (table or bin): the layer cannot keep the arm off them")
    for s in (*scene.supports, scene.workspace):
        vals = (*s.low, *s.high)
        if not all(math.isfinite(v) for v in vals) or not all(lo <= hi for lo, hi in zip(s.low, s.high, strict=True)):
            raise SceneError(f"scene box {s.name or '(unnamed)'!r} is not a finite box: {s.low}..{s.high}")
    if not all(math.isfinite(v) for v in scene.robot_base):
        raise SceneError(f"the robot's base {scene.robot_base} is not finite")


_extent = lru_cache(maxsize=64)(extent)   # a tick asks the same few (part, frame) pairs many times


def min_site_z(lim: ArmLimits, f: Frame, x0: float, x1: float, y0: float, y1: float) -> float:
    """The lowest grip-site height at which every tool part, with site axes `f`, clears the supports
    under its footprint when the site sweeps over [x0, x1] x [y0, y1]."""
    return lowest_site_z(((p.boxes, p.clearance_m) for p in lim.parts), lim.supports, f, x0, x1, y0, y1,
                         lim.support_margin_m, lim.support_side_margin_m, _extent)


def clear_of_supports(now: Vec3, nxt: Vec3, f: Frame, f_next: Frame, lim: ArmLimits) -> bool:
    """The tool clears every support from `now` to `nxt`: over the swept footprint, at the lower of both heights."""
    x0, x1 = min(now[0], nxt[0]), max(now[0], nxt[0])
    y0, y1 = min(now[1], nxt[1]), max(now[1], nxt[1])
    return min(now[2], nxt[2]) >= max(min_site_z(lim, f, x0, x1, y0, y1), min_site_z(lim, f_next, x0, x1, y0, y1))


def within_reach(p: Vec3, lim: ArmLimits) -> bool:
    return math.dist(p, lim.shoulder) <= lim.reach_m


def inside_box(p: Vec3, lim: ArmLimits) -> bool:
    return all(lo <= v <= hi for v, lo, hi in zip(p, lim.box_low, lim.box_high, strict=True))
