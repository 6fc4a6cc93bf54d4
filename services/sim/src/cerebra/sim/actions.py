"""What every simulated (or bridged) robot's command path shares: the action vector checked against its
spec, and the errors SimServicer maps to gRPC status codes."""

from __future__ import annotations

import math
from collections.abc import Sequence


class ActionError(ValueError):
    """A malformed action (wrong length, NaN/inf): INVALID_ARGUMENT."""


class TwistError(ValueError):
    """A malformed twist (NaN/inf): INVALID_ARGUMENT."""


class WrongRobotError(RuntimeError):
    """A command this robot does not take (SendTwist on the arm): FAILED_PRECONDITION."""


def clip_action(values: Sequence[float], low: Sequence[float], high: Sequence[float]) -> tuple[list[float], bool]:
    """The values clipped to [low, high] and whether any was; ActionError for a wrong length or NaN/inf."""
    if len(values) != len(low):
        raise ActionError(f"action must have {len(low)} values (dim {len(low)}), got {len(values)}")
    bad = [i for i, v in enumerate(values) if not math.isfinite(v)]
    if bad:
        raise ActionError(f"action values must be finite; not at index {', '.join(map(str, bad))}")
    applied = [min(max(v, lo), hi) for v, lo, hi in zip(values, low, high, strict=True)]
    return applied, applied != list(values)
