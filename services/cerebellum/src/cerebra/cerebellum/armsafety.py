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

from cerebra.common.armgeometry import Frame, Quat, Vec3, frame, tilt, turned, uprighting, wrap, yaw

# The envelope lives in armlimits.py; its names are this layer's public ones too.
from .armlimits import (
    POSITION_NAMES,
    ROTATION_NAMES,
    ArmLimits,
    SceneError,
    arm_limits,
    check_action_names,
    clear_of_supports,
    inside_box,
    min_site_z,
    within_reach,
)

__all__ = ["POSITION_NAMES", "ROTATION_NAMES", "ArmLimits", "SceneError", "arm_limits", "check_action_names",
           "clear_of_supports", "inside_box", "min_site_z", "within_reach", "guard", "GuardInput", "GuardState",
           "Guarded"]

NONFINITE, CLIPPED, RATE_LIMIT = "nonfinite", "clipped", "rate_limit"
WORKSPACE, TABLE_HEIGHT, TABLE_CONTACT, WATCHDOG = "workspace", "table_height", "table_contact", "watchdog"
ORIENTATION, RECOVER = "orientation", "recover"
# Status.interventions keys and the `kind` label of cerebra_cerebellum_arm_interventions_total.
ARM_INTERVENTIONS: tuple[str, ...] = (NONFINITE, CLIPPED, RATE_LIMIT, WORKSPACE, TABLE_HEIGHT, TABLE_CONTACT,
                                      WATCHDOG, ORIENTATION, RECOVER)
EEF_NAMES = ("eef_x", "eef_y", "eef_z")
QUAT_NAMES = ("eef_qx", "eef_qy", "eef_qz", "eef_qw")   # robosuite's order: x, y, z, w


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
