"""The arm's hard safety layer, pure: whatever the brain proposes, every tick, becomes a safe action.

In order (docs/CONTRACTS.md, "Cerebellum: the arm"):
- a table contact (any robot link but the fingers on the table) stops and backs off: `backoff_dz`
  up, nothing else, for `backoff_steps` steps after the last contact ("table_contact");
- no fresh proposal (none from the brain, stale, or no observation to check it against) -> the zero
  action, which holds the pose in delta OSC and holds the gripper, whose action acts by sign
  ("watchdog"); a proposal with NaN/inf anywhere -> the zero action ("nonfinite");
- clipped to the action bounds ("clipped"), then each dimension's change from the action sent last
  step capped at `rate_cap` ("rate_limit");
- the end effector's next position is predicted as eef + (dx, dy, dz) * `osc_scale_m` (the OSC
  goal); the motion that would take it out of the (shrunk) workspace box is removed ("workspace"),
  and the motion that would take it below the table top plus a margin ("table_height"). Motion is
  removed, not added (the hand's lift below aside): an end effector already outside may move back in,
  at the brain's pace;
- the roll and pitch that would tilt the gripper's approach axis (the eef frame's z, from the state's
  quaternion) further than `max_tilt_rad` from straight down, or so far that the hand would reach below
  the table at this height, are removed ("workspace"); within `wall_band_m` of the box's faces, roll and
  pitch are removed altogether (the OSC holds the grip site poorly while it turns: rotations made it
  drift out of the box);
- the hand's lowest point, from its bounding box (`hand_box`, in the grip site's frame) turned by the
  orientation now and the one the rotation leads to (tilt and yaw of its long axis), is kept
  `hand_clearance_m` above the table floor: the floor of the position check rises by as much as the
  hand reaches below the grip site ("table_height"); a hand already below that (the OSC sags when
  driven into its reach limits) is lifted back, its sideways motion removed ("table_height"): the one
  motion the layer adds besides the back-off.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from cerebra.common.arm import ARM, ArmSpec

NONFINITE, CLIPPED, RATE_LIMIT = "nonfinite", "clipped", "rate_limit"
WORKSPACE, TABLE_HEIGHT, TABLE_CONTACT, WATCHDOG = "workspace", "table_height", "table_contact", "watchdog"
# Status.interventions keys and the `kind` label of cerebra_cerebellum_arm_interventions_total.
ARM_INTERVENTIONS: tuple[str, ...] = (NONFINITE, CLIPPED, RATE_LIMIT, WORKSPACE, TABLE_HEIGHT, TABLE_CONTACT,
                                      WATCHDOG)
POSITION_NAMES = ("dx", "dy", "dz")
ROTATION_NAMES = ("dax", "day", "daz")
EEF_NAMES = ("eef_x", "eef_y", "eef_z")
QUAT_NAMES = ("eef_qx", "eef_qy", "eef_qz", "eef_qw")   # robosuite's order: x, y, z, w

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]


@dataclass(frozen=True)
class ArmLimits:
    """The envelope, in the spec's action order."""

    low: tuple[float, ...]
    high: tuple[float, ...]
    rate_cap: tuple[float, ...]
    pos_axes: tuple[int, int, int]    # action indices of dx, dy, dz
    rot_axes: tuple[int, int, int] | None   # ... of dax, day, daz (None: the spec has no rotation)
    osc_scale_m: float
    osc_rot_scale_rad: float
    max_tilt_rad: float
    hand_low: Vec3                    # the hand's bounding box in the grip site's frame
    hand_high: Vec3
    hand_clearance_m: float
    wall_band_m: float
    box_low: Vec3                     # where the predicted end effector may go (z low: the table floor)
    box_high: Vec3
    backoff_dz: float
    backoff_steps: int

    @property
    def zero(self) -> tuple[float, ...]:
        return (0.0,) * len(self.low)


def arm_limits(names: Sequence[str], low: Sequence[float], high: Sequence[float], arm: ArmSpec = ARM) -> ArmLimits:
    """The envelope for a spec's action names and bounds, from the arm's facts. ValueError when the
    spec lacks a position dimension (the workspace cannot be kept without it)."""
    missing = [n for n in POSITION_NAMES if n not in names]
    if missing:
        raise ValueError(f"the action spec lacks {', '.join(missing)}: cannot keep the workspace")
    default_cap = min(arm.rate_cap)
    caps = tuple(arm.rate_cap[arm.action_names.index(n)] if n in arm.action_names else default_cap for n in names)
    m, ws = arm.workspace_margin_m, arm.workspace
    floor = arm.table_height_m + arm.table_margin_m
    axes = (names.index("dx"), names.index("dy"), names.index("dz"))
    rot = (names.index("dax"), names.index("day"), names.index("daz")) if all(n in names for n in ROTATION_NAMES) \
        else None
    return ArmLimits(tuple(low), tuple(high), caps, axes, rot, arm.osc_pos_scale_m, arm.osc_rot_scale_rad,
                     arm.max_tilt_rad, arm.hand_box.low, arm.hand_box.high, arm.hand_clearance_m, arm.wall_band_m,
                     (ws.low[0] + m, ws.low[1] + m, floor), (ws.high[0] - m, ws.high[1] - m, ws.high[2] - m),
                     arm.backoff_dz, arm.backoff_steps)


@dataclass(frozen=True)
class GuardState:
    last: tuple[float, ...]    # the action sent last step (the rate limit's reference)
    backoff_left: int = 0      # back-off steps still to go


@dataclass(frozen=True)
class GuardInput:
    proposal: tuple[float, ...] | None   # the brain's action for this step (None: none fresh)
    eef: Vec3 | None                     # the latest end-effector position (None: unknown)
    table_contact: bool                  # a robot link (fingers aside) touched the table this step
    eef_quat: Quat | None = None         # the latest end-effector orientation (None: not checked)


@dataclass(frozen=True)
class Guarded:
    action: tuple[float, ...]
    kinds: tuple[str, ...]     # the interventions of this step (ARM_INTERVENTIONS), in order
    state: GuardState


def guard(inp: GuardInput, st: GuardState, lim: ArmLimits) -> Guarded:
    """This step's safe action."""
    if inp.table_contact or st.backoff_left > 0:
        left = lim.backoff_steps if inp.table_contact else st.backoff_left
        return _back_off(inp.eef, left, lim)
    if inp.proposal is None or inp.eef is None:
        return Guarded(lim.zero, (WATCHDOG,), GuardState(lim.zero))
    if not all(math.isfinite(v) for v in inp.proposal) or len(inp.proposal) != len(lim.low):
        return Guarded(lim.zero, (NONFINITE,), GuardState(lim.zero))
    kinds: list[str] = []
    act = clip(inp.proposal, lim.low, lim.high)
    if act != inp.proposal:
        kinds.append(CLIPPED)
    capped = rate_limit(act, st.last, lim.rate_cap)
    if capped != act:
        kinds.append(RATE_LIMIT)
    act, rise, lift = capped, 0.0, False
    if inp.eef_quat is not None and lim.rot_axes is not None:
        act, rise = keep_upright(capped, inp.eef, inp.eef_quat, lim)
        lift = sagging(inp.eef, frame(inp.eef_quat), lim)
    act, hit = keep_inside(act, inp.eef, lim, rise, lift)
    kinds.extend(hit)
    turned = lim.rot_axes is not None and any(act[i] != capped[i] for i in lim.rot_axes)
    if turned and WORKSPACE not in kinds:
        kinds.append(WORKSPACE)
    return Guarded(act, tuple(kinds), GuardState(act))


def _back_off(eef: Vec3 | None, left: int, lim: ArmLimits) -> Guarded:
    act = list(lim.zero)
    act[lim.pos_axes[2]] = lim.backoff_dz
    up = tuple(act)
    if eef is not None:
        up, _ = keep_inside(up, eef, lim)
    return Guarded(up, (TABLE_CONTACT,), GuardState(up, left - 1))


def clip(values: Sequence[float], low: Sequence[float], high: Sequence[float]) -> tuple[float, ...]:
    return tuple(min(max(v, lo), hi) for v, lo, hi in zip(values, low, high, strict=True))


def rate_limit(values: Sequence[float], last: Sequence[float], cap: Sequence[float]) -> tuple[float, ...]:
    """Each dimension within `cap` of the last action's."""
    return tuple(min(max(v, p - c), p + c) for v, p, c in zip(values, last, cap, strict=True))


def keep_inside(act: tuple[float, ...], eef: Vec3, lim: ArmLimits, floor_rise_m: float = 0.0,
                lift: bool = False) -> tuple[tuple[float, ...], tuple[str, ...]]:
    """Remove the position motion whose predicted goal leaves the box (its floor raised by
    `floor_rise_m`): (action, interventions). `lift`: the hand is below its floor; it goes back up (at
    most the action's bound), and no sideways."""
    out, kinds = list(act), []
    iz = lim.pos_axes[2]
    for k, i in enumerate(lim.pos_axes):
        s = lim.osc_scale_m
        low = lim.box_low[k] + (floor_rise_m if k == 2 else 0.0)
        most = max((lim.box_high[k] - eef[k]) / s, 0.0)    # outward motion only: never push
        least = min((low - eef[k]) / s, 0.0)
        if lift and k == 2:
            least = min(max((low - eef[k]) / s, least), lim.high[iz])
        v = 0.0 if lift and k < 2 and out[i] != 0.0 else min(max(out[i], least), most)
        if v != out[i]:
            kind = TABLE_HEIGHT if lift or (k == 2 and v > out[i]) else WORKSPACE
            if kind not in kinds:
                kinds.append(kind)
            out[i] = v
    return tuple(out), tuple(kinds)


def approach_axis(q: Quat) -> Vec3:
    """The eef frame's z axis in the world (unit quaternion x, y, z, w): straight down = (0, 0, -1)."""
    x, y, z, w = q
    return (2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y))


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


def tilt(axis: Vec3) -> float:
    """Angle of an approach axis from straight down, radians."""
    return math.acos(min(1.0, max(-1.0, -axis[2] / max(math.hypot(*axis), 1e-12))))


def near_a_face(eef: Vec3, lim: ArmLimits) -> bool:
    """Within the wall band of any face of the kept box (the floor included)."""
    band = lim.wall_band_m
    return any(p - lo < band or hi - p < band for p, lo, hi in zip(eef, lim.box_low, lim.box_high, strict=True))


Frame = tuple[Vec3, Vec3, Vec3]


def frame(q: Quat) -> Frame:
    """The eef frame's x, y, z axes in the world (unit quaternion x, y, z, w)."""
    x, y, z, w = q
    return ((1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y)),
            (2 * (x * y - w * z), 1 - 2 * (x * x + z * z), 2 * (y * z + w * x)),
            approach_axis(q))


def turned(f: Frame, rx: float, ry: float, rz: float) -> Frame:
    """The frame turned by the world-frame axis-angle (rx, ry, rz)."""
    return (rotate(f[0], rx, ry, rz), rotate(f[1], rx, ry, rz), rotate(f[2], rx, ry, rz))


def hand_drop(lim: ArmLimits, f: Frame) -> float:
    """How far the hand's lowest point lies below the grip site in frame `f` (negative: above): the
    lowest corner of its bounding box, axis by axis."""
    return -sum(min(lo * a[2], hi * a[2]) for lo, hi, a in zip(lim.hand_low, lim.hand_high, f, strict=True))


def floor_rise(lim: ArmLimits, f: Frame) -> float:
    """How much higher than the floor the grip site must stay, in frame `f`, for the hand to keep its
    clearance above the floor."""
    return max(0.0, hand_drop(lim, f) + lim.hand_clearance_m)


def sagging(eef: Vec3, f: Frame, lim: ArmLimits) -> bool:
    """Tilted so far that the hand reaches below the grip site, and half its clearance below its floor
    already (held at the floor, the hand still moves sideways)."""
    floor = lim.box_low[2] + floor_rise(lim, f) - lim.hand_clearance_m / 2
    return hand_drop(lim, f) > 0.0 and eef[2] < floor


def keep_upright(act: tuple[float, ...], eef: Vec3, q: Quat, lim: ArmLimits) -> tuple[tuple[float, ...], float]:
    """Remove roll and pitch (yaw kept) near a face of the box, or when the predicted tilt grows past
    the limit or past what the height allows: (action, the floor rise of the tilt it leads to)."""
    assert lim.rot_axes is not None
    ix, iy, iz = lim.rot_axes
    f, s = frame(q), lim.osc_rot_scale_rad
    f_next = turned(f, act[ix] * s, act[iy] * s, act[iz] * s)
    now, nxt = tilt(f[2]), tilt(f_next[2])
    rise_now, rise_next = floor_rise(lim, f), floor_rise(lim, f_next)
    too_low = eef[2] < lim.box_low[2] + rise_next and rise_next > rise_now
    if not near_a_face(eef, lim) and (nxt <= now or (nxt <= lim.max_tilt_rad and not too_low)):
        return act, max(rise_now, rise_next)
    out = list(act)
    out[ix] = out[iy] = 0.0
    return tuple(out), max(rise_now, floor_rise(lim, turned(f, 0.0, 0.0, act[iz] * s)))
