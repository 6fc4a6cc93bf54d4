"""The arm's hard safety layer, pure: whatever the brain proposes, every tick, becomes a safe action.

The layer predicts the next state from the present one and the command (the OSC goal: position
eef + (dx, dy, dz) * `osc_scale_m`, orientation turned by (dax, day, daz) * `osc_rot_scale_rad`) and
sends a command whose predicted state keeps every invariant (docs/CONTRACTS.md, "Cerebellum: the arm"):
- the grip site inside the scene's workspace, shrunk by its margin, and within the arm's reach of
  its shoulder ("workspace");
- every part of the tool (hand and fingers, boxes turned by the orientation now and next) above the
  top of every support under it by the margin, the hand by its clearance too; on the way there, not
  only at the goal ("table_height");
- the approach axis within `max_tilt_rad` of straight down, the yaw within `max_yaw_rad` of the
  episode's first ("orientation").

When the present state already breaks one (drift, a push, a start outside), the brain's motion on that
part gives way to the way back, at most `recover_rate` a step ("recover"). The order, when invariants
conflict, highest first: support clearance (lift), workspace and reach, orientation, the brain's intent.

Before all that: a table contact backs off up for `backoff_steps` ("table_contact"); no fresh proposal
or no state to check it against holds the pose with the zero action ("watchdog"); NaN/inf or a wrong
length gives the zero action ("nonfinite"); values are clipped to the bounds ("clipped") and each
dimension's change capped at `rate_cap` ("rate_limit"). Hold and NaN still bring a violated state back.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from functools import lru_cache

from cerebra.common.arm import ARM, ArmSpec, Box, Scene
from cerebra.common.armgeometry import Frame, Quat, Vec3, extent, frame, tilt, top_under, turned, uprighting, wrap, yaw

NONFINITE, CLIPPED, RATE_LIMIT = "nonfinite", "clipped", "rate_limit"
WORKSPACE, TABLE_HEIGHT, TABLE_CONTACT, WATCHDOG = "workspace", "table_height", "table_contact", "watchdog"
ORIENTATION, RECOVER = "orientation", "recover"
# Status.interventions keys and the `kind` label of cerebra_cerebellum_arm_interventions_total.
ARM_INTERVENTIONS: tuple[str, ...] = (NONFINITE, CLIPPED, RATE_LIMIT, WORKSPACE, TABLE_HEIGHT, TABLE_CONTACT,
                                      WATCHDOG, ORIENTATION, RECOVER)
POSITION_NAMES = ("dx", "dy", "dz")
ROTATION_NAMES = ("dax", "day", "daz")
EEF_NAMES = ("eef_x", "eef_y", "eef_z")
QUAT_NAMES = ("eef_qx", "eef_qy", "eef_qz", "eef_qw")   # robosuite's order: x, y, z, w


class SceneError(ValueError):
    """A scene the layer cannot guard (the message names what is wrong)."""


@dataclass(frozen=True)
class Part:
    """A piece of the tool: boxes in the grip site's frame, kept `clearance_m` above the supports' margin."""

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
    parts = (Part((arm.hand_box,), arm.hand_clearance_m), Part(arm.finger_boxes, 0.0))
    lim = ArmLimits(tuple(low), tuple(high), caps, axes, rot, arm.osc_pos_scale_m, arm.osc_rot_scale_rad,
                    arm.max_tilt_rad, arm.max_yaw_rad, arm.max_turn, arm.max_turn_near_face, arm.wall_band_m, parts, scene.supports, arm.support_margin_m,
                    arm.support_side_margin_m, box_low, box_high, (b[0], b[1], b[2] + arm.shoulder_height_m), arm.reach_m, arm.recover_rate,
                    arm.backoff_dz, arm.backoff_steps)
    highest = max(scene.supports, key=lambda s: s.high[2])
    if min_site_z(lim, upright_frame(), highest.low[0], highest.high[0], highest.low[1], highest.high[1]) \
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


def upright_frame() -> Frame:
    return ((1.0, 0.0, 0.0), (0.0, -1.0, 0.0), (0.0, 0.0, -1.0))


@dataclass(frozen=True)
class GuardState:
    last: tuple[float, ...]       # the action sent last step (the rate limit's reference)
    backoff_left: int = 0         # back-off steps still to go
    yaw_ref: float | None = None  # the yaw at the episode's first checked step


@dataclass(frozen=True)
class GuardInput:
    proposal: tuple[float, ...] | None   # the brain's action for this step (None: none fresh)
    eef: Vec3 | None                     # the latest end-effector position (None: unknown)
    table_contact: bool                  # a robot link (fingers aside) touched a support this step
    eef_quat: Quat | None = None         # the latest end-effector orientation (None: unknown -> hold)


@dataclass(frozen=True)
class Guarded:
    action: tuple[float, ...]
    kinds: tuple[str, ...]     # the interventions of this step (ARM_INTERVENTIONS), in order
    state: GuardState


def guard(inp: GuardInput, st: GuardState, lim: ArmLimits) -> Guarded:
    """This step's safe action."""
    if inp.table_contact or st.backoff_left > 0:
        left = lim.backoff_steps if inp.table_contact else st.backoff_left
        return _back_off(inp.eef, left, st, lim)
    if inp.eef is None or inp.eef_quat is None or not _finite(inp.eef) or not _finite(inp.eef_quat):
        return Guarded(lim.zero, (WATCHDOG,), replace(st, last=lim.zero))
    kinds: list[str] = []
    if inp.proposal is None:
        act, kinds = lim.zero, [WATCHDOG]
    elif len(inp.proposal) != len(lim.low) or not _finite(inp.proposal):
        act, kinds = lim.zero, [NONFINITE]
    else:
        act = clip(inp.proposal, lim.low, lim.high)
        if act != inp.proposal:
            kinds.append(CLIPPED)
        capped = rate_limit(act, st.last, lim.rate_cap)
        if capped != act:
            kinds.append(RATE_LIMIT)
        act = capped
    f = frame(inp.eef_quat)
    yaw_ref = st.yaw_ref if st.yaw_ref is not None else yaw(f)
    out = list(act)
    f_next = f
    if lim.rot_axes is not None:
        rot, f_next, rot_kinds = keep_oriented(tuple(act[i] for i in lim.rot_axes), inp.eef, f, yaw_ref, lim)
        for i, v in zip(lim.rot_axes, rot, strict=True):
            out[i] = v
        kinds.extend(k for k in rot_kinds if k not in kinds)
    pos_in = tuple(act[i] for i in lim.pos_axes)
    cleared = keep_clear(pos_in, inp.eef, f, f_next, lim)
    if cleared is None:   # the turn alone would take the tool into a support: no turn this step
        assert lim.rot_axes is not None
        for i in lim.rot_axes:
            out[i] = 0.0
        if ORIENTATION not in kinds:
            kinds.append(ORIENTATION)
        cleared = keep_clear(pos_in, inp.eef, f, f, lim)
        assert cleared is not None   # without a turn, staying put always keeps a state that passed
    pos, pos_kinds = cleared
    for i, v in zip(lim.pos_axes, pos, strict=True):
        out[i] = v
    kinds.extend(k for k in pos_kinds if k not in kinds)
    done = tuple(out)
    return Guarded(done, tuple(kinds), GuardState(done, 0, yaw_ref))


def _finite(values: Sequence[float]) -> bool:
    return all(math.isfinite(v) for v in values)


def _back_off(eef: Vec3 | None, left: int, st: GuardState, lim: ArmLimits) -> Guarded:
    act = list(lim.zero)
    if eef is not None and _finite(eef):
        act[lim.pos_axes[2]] = min(lim.backoff_dz, max((lim.box_high[2] - eef[2]) / lim.osc_scale_m, 0.0))
    else:
        act[lim.pos_axes[2]] = lim.backoff_dz
    up = tuple(act)
    return Guarded(up, (TABLE_CONTACT,), GuardState(up, left - 1, st.yaw_ref))


def clip(values: Sequence[float], low: Sequence[float], high: Sequence[float]) -> tuple[float, ...]:
    return tuple(min(max(v, lo), hi) for v, lo, hi in zip(values, low, high, strict=True))


def rate_limit(values: Sequence[float], last: Sequence[float], cap: Sequence[float]) -> tuple[float, ...]:
    """Each dimension within `cap` of the last action's."""
    return tuple(min(max(v, p - c), p + c) for v, p, c in zip(values, last, cap, strict=True))


# ---- orientation ------------------------------------------------------------------------------------
def near_a_face(eef: Vec3, lim: ArmLimits) -> bool:
    """Within the wall band of any face of the kept box (the floor included)."""
    band = lim.wall_band_m
    return any(p - lo < band or hi - p < band for p, lo, hi in zip(eef, lim.box_low, lim.box_high, strict=True))


def keep_oriented(rot: tuple[float, ...], eef: Vec3, f: Frame, yaw_ref: float,
                  lim: ArmLimits) -> tuple[tuple[float, float, float], Frame, tuple[str, ...]]:
    """The rotation command (action units) whose predicted orientation keeps tilt and yaw, the frame it
    leads to, and the interventions. Tilted or turned past a limit already: back at the recover rate."""
    s = lim.osc_rot_scale_rad
    kinds: list[str] = []
    near = near_a_face(eef, lim)
    most_turn = lim.max_turn_near_face if near else lim.max_turn
    norm = math.sqrt(sum(v * v for v in rot))
    if norm > most_turn:
        rot = tuple(v * most_turn / norm for v in rot)
        kinds.append(ORIENTATION)
    rx, ry, rz = rot[0] * s, rot[1] * s, rot[2] * s
    most = lim.recover_rate * s
    if tilt(f) > lim.max_tilt_rad:
        rx, ry = uprighting(f, min(most, tilt(f) - lim.max_tilt_rad + 0.5 * most))
        kinds.append(RECOVER)
    elif (rx or ry) and (near or tilt(turned(f, rx, ry, rz)) > lim.max_tilt_rad):
        rx = ry = 0.0     # near a face the OSC holds the grip site poorly while it rolls or pitches
        if ORIENTATION not in kinds:
            kinds.append(ORIENTATION)
    dev = wrap(yaw(f) - yaw_ref)
    if abs(dev) > lim.max_yaw_rad:
        rz = -math.copysign(min(most, abs(dev) - lim.max_yaw_rad + 0.5 * most), dev)
        if RECOVER not in kinds:
            kinds.append(RECOVER)
    elif abs(dev + rz) > lim.max_yaw_rad:
        rz = math.copysign(lim.max_yaw_rad, dev + rz) - dev
        if ORIENTATION not in kinds:
            kinds.append(ORIENTATION)
    return (rx / s, ry / s, rz / s), turned(f, rx, ry, rz), tuple(kinds)


# ---- position ---------------------------------------------------------------------------------------
_extent = lru_cache(maxsize=64)(extent)   # a tick asks the same few (part, frame) pairs many times


def min_site_z(lim: ArmLimits, f: Frame, x0: float, x1: float, y0: float, y1: float) -> float:
    """The lowest grip-site height at which every tool part, with site axes `f`, clears the supports
    under its footprint when the site sweeps over [x0, x1] x [y0, y1]."""
    need = -math.inf
    for part in lim.parts:
        lo, hi = _extent(part.boxes, f)
        m = lim.support_side_margin_m
        top = top_under(lim.supports, x0 + lo[0] - m, x1 + hi[0] + m, y0 + lo[1] - m, y1 + hi[1] + m)
        need = max(need, top + lim.support_margin_m + part.clearance_m - lo[2])
    return need


def clear_of_supports(now: Vec3, nxt: Vec3, f: Frame, f_next: Frame, lim: ArmLimits) -> bool:
    """The tool clears every support from `now` to `nxt`: over the swept footprint, at the lower of both heights."""
    x0, x1 = min(now[0], nxt[0]), max(now[0], nxt[0])
    y0, y1 = min(now[1], nxt[1]), max(now[1], nxt[1])
    return min(now[2], nxt[2]) >= max(min_site_z(lim, f, x0, x1, y0, y1), min_site_z(lim, f_next, x0, x1, y0, y1))


def within_reach(p: Vec3, lim: ArmLimits) -> bool:
    return math.dist(p, lim.shoulder) <= lim.reach_m


def inside_box(p: Vec3, lim: ArmLimits) -> bool:
    return all(lo <= v <= hi for v, lo, hi in zip(p, lim.box_low, lim.box_high, strict=True))


def keep_clear(pos: tuple[float, ...], eef: Vec3, f: Frame, f_next: Frame,
               lim: ArmLimits) -> tuple[tuple[float, float, float], tuple[str, ...]] | None:
    """The position command whose predicted grip site keeps the workspace, the reach and the supports'
    clearance: the brain's, with motion removed axis by axis (a lift added when the way ahead rises), or,
    when the present state breaks one, the way back. None: no motion keeps them with the frame turned to
    `f_next` (staying put with `f_next == f` always does)."""
    s = lim.osc_scale_m
    if not (inside_box(eef, lim) and within_reach(eef, lim) and clear_of_supports(eef, eef, f, f, lim)):
        return _recover(eef, f, lim), (RECOVER,)
    want = (eef[0] + pos[0] * s, eef[1] + pos[1] * s, eef[2] + pos[2] * s)
    top = min(lim.box_high[2], eef[2] + lim.high[lim.pos_axes[2]] * s)
    for keep_x, keep_y in ((True, True), (False, True), (True, False), (False, False)):
        x = min(max(want[0], lim.box_low[0]), lim.box_high[0]) if keep_x else eef[0]
        y = min(max(want[1], lim.box_low[1]), lim.box_high[1]) if keep_y else eef[1]
        x0, x1, y0, y1 = min(x, eef[0]), max(x, eef[0]), min(y, eef[1]), max(y, eef[1])
        sweep = max(min_site_z(lim, f, x0, x1, y0, y1), min_site_z(lim, f_next, x0, x1, y0, y1))
        floor = max(lim.box_low[2], sweep)
        z = min(max(want[2], floor), top)
        p = (x, y, z)
        # the goal above the floor, and the way there clear at the lower of both heights (clear_of_supports)
        if z < floor or eef[2] < sweep or not within_reach(p, lim):
            continue
        out = tuple(pos[k] if p[k] == want[k] else (p[k] - eef[k]) / s for k in range(3))   # exact when unchanged
        return (out[0], out[1], out[2]), _what_changed(pos, (out[0], out[1], out[2]), want, p)
    if f_next is not f:
        return None
    return (0.0, 0.0, 0.0), ((WORKSPACE,) if any(pos) else ())


def _what_changed(pos: tuple[float, ...], out: tuple[float, float, float], want: Vec3, p: Vec3) -> tuple[str, ...]:
    kinds: list[str] = []
    if out[2] > pos[2] + 1e-12:
        kinds.append(TABLE_HEIGHT)
    if any(abs(a - b) > 1e-12 for a, b in zip(want[:2], p[:2], strict=True)) or out[2] < pos[2] - 1e-12:
        kinds.append(WORKSPACE)
    return tuple(kinds)


def _recover(eef: Vec3, f: Frame, lim: ArmLimits) -> tuple[float, float, float]:
    """The way back, at most the recover rate per axis: up first when the tool is below a support's
    clearance (nothing is above), else into the box and toward the shoulder."""
    r = lim.recover_rate
    if not clear_of_supports(eef, eef, f, f, lim):
        return 0.0, 0.0, min(r, lim.high[lim.pos_axes[2]])
    step = [0.0, 0.0, 0.0]
    for k in range(3):
        if eef[k] < lim.box_low[k]:
            step[k] = min(r, (lim.box_low[k] - eef[k]) / lim.osc_scale_m + 0.2 * r)
        elif eef[k] > lim.box_high[k]:
            step[k] = -min(r, (eef[k] - lim.box_high[k]) / lim.osc_scale_m + 0.2 * r)
    d = math.dist(eef, lim.shoulder)
    if d > lim.reach_m:
        for k in range(3):
            step[k] += (lim.shoulder[k] - eef[k]) / d * r
    out = (min(max(step[0], -r), r), min(max(step[1], -r), r), min(max(step[2], -r), r))
    s = lim.osc_scale_m
    nxt = (eef[0] + out[0] * s, eef[1] + out[1] * s, eef[2] + out[2] * s)
    if not clear_of_supports(eef, nxt, f, f, lim):   # the way back passes over a support: over it, higher
        return 0.0, 0.0, min(r, lim.high[lim.pos_axes[2]])
    return out
