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
  only ever removed, never added: an end effector already outside may move back in, at the brain's pace.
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
EEF_NAMES = ("eef_x", "eef_y", "eef_z")

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class ArmLimits:
    """The envelope, in the spec's action order."""

    low: tuple[float, ...]
    high: tuple[float, ...]
    rate_cap: tuple[float, ...]
    pos_axes: tuple[int, int, int]    # action indices of dx, dy, dz
    osc_scale_m: float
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
    return ArmLimits(tuple(low), tuple(high), caps, axes, arm.osc_pos_scale_m,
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
    act, hit = keep_inside(capped, inp.eef, lim)
    kinds.extend(hit)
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


def keep_inside(act: tuple[float, ...], eef: Vec3, lim: ArmLimits) -> tuple[tuple[float, ...], tuple[str, ...]]:
    """Remove the position motion whose predicted goal leaves the box: (action, interventions)."""
    out, kinds = list(act), []
    for k, i in enumerate(lim.pos_axes):
        s = lim.osc_scale_m
        most = max((lim.box_high[k] - eef[k]) / s, 0.0)    # outward motion only: never push
        least = min((lim.box_low[k] - eef[k]) / s, 0.0)
        v = min(max(out[i], least), most)
        if v != out[i]:
            kind = TABLE_HEIGHT if k == 2 and v > out[i] else WORKSPACE
            if kind not in kinds:
                kinds.append(kind)
            out[i] = v
    return tuple(out), tuple(kinds)
