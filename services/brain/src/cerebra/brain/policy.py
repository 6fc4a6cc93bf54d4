"""The one small policy interface every backend implements (openpi style).

A backend gets an `Observation` and returns an `Inference`: one action or a
chunk of actions (`action_dt_s` apart) plus the model's raw text. Errors are
typed so the HTTP adapter can map them to honest status codes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np


@dataclass(frozen=True)
class Action:
    linear_x: float
    angular_z: float

    def clamped(self, max_lin: float, max_ang: float) -> Action:
        return Action(_clamp(self.linear_x, max_lin), _clamp(self.angular_z, max_ang))

    def as_dict(self) -> dict[str, float]:
        return {"linear_x": self.linear_x, "angular_z": self.angular_z}


@dataclass(frozen=True)
class ActionVector:
    """One action of a robot whose actions are vectors (the arm: `cerebra.common.arm.ARM.action_names`)."""

    values: tuple[float, ...]

    def as_dict(self) -> dict[str, list[float]]:
        return {"values": list(self.values)}


def _clamp(v: float, limit: float) -> float:
    return max(-limit, min(limit, float(v)))


@dataclass
class Observation:
    """What the brain sees for one request. `image` is decoded lazily by the adapter on request."""

    instruction: str
    jpeg: bytes
    image_b64: str
    sensor_context: dict[str, Any] | None = None
    timestamp: float | None = None
    image_bgr: np.ndarray | None = None  # decoded at the size the backend asked for (Policy.decode_width)
    # The arm's request shape (cerebra.brain.arm): named camera images (JPEG/PNG bytes, and decoded BGR)
    # and the state vector in `state_names` order.
    images: dict[str, bytes] = field(default_factory=dict)
    images_bgr: dict[str, np.ndarray] = field(default_factory=dict)
    state: list[float] | None = None
    state_names: list[str] | None = None

    @property
    def scan(self) -> dict[str, Any] | None:
        ctx = self.sensor_context or {}
        scan = ctx.get("scan") if isinstance(ctx, dict) else None
        return scan if isinstance(scan, dict) else None


@dataclass
class Inference:
    actions: list[Action]
    raw: str = ""
    action_dt_s: float | None = None  # set for chunks
    model: str | None = None  # overrides the policy's model name (e.g. "rule:keyword")
    extra: dict[str, Any] = field(default_factory=dict)
    vectors: list[ActionVector] = field(default_factory=list)  # an arm answer's actions (then `actions` is empty)
    # The task contract (docs/CONTRACTS.md): `done` = the backend says the instruction is carried out (its
    # reason; None = not done); `progress` = a short note on what it is doing ("" = none).
    done: str | None = None
    progress: str = ""

    @property
    def action(self) -> Action:
        return self.actions[0]


class BrainError(Exception):
    """An error with an HTTP status and a message that is safe to show to clients."""

    status = 500

    def __init__(self, detail: str) -> None:
        super().__init__(detail)
        self.detail = detail


class BadInputError(BrainError):
    status = 400


class ImageError(BadInputError):
    """A schema-valid image whose pixels cannot be used: not a JPEG or PNG, corrupt, undecodable or over
    the pixel limit. No JSON Schema can say "decodable", so /act does not refuse it: the answer is the zero
    action with `image_error` naming why (app.unusable_image), which the cerebellum counts as `bad_image`."""


class ModelOutputError(BrainError):
    """The model answered but its text is not an action (502, raw text included)."""

    status = 502

    def __init__(self, detail: str, raw: str) -> None:
        super().__init__(detail)
        self.raw = raw


class UpstreamError(BrainError):
    status = 502


class UpstreamTimeoutError(BrainError):
    status = 504


class NotReadyError(BrainError):
    status = 503


class UpstreamUnavailableError(BrainError):
    """The model server cannot be reached (or is known to be down): 503, retry after `retry_after_s`."""

    status = 503

    def __init__(self, detail: str, retry_after_s: float = 1.0) -> None:
        super().__init__(detail)
        self.retry_after_s = retry_after_s


class ConfigError(Exception):
    """A setting that makes the backend unusable; raised at start-up, names the setting."""


class Policy(Protocol):
    """What /act needs from a backend."""

    backend: str
    model: str
    device: str
    # Width the image is decoded at for infer(): 0 = full size; otherwise the JPEG is decoded
    # reduced 2/4/8x (cheap) as long as it stays at least this wide (1 = the smallest decode).
    decode_width: int
    # False = one inference at a time (a loaded model); True = thread-safe.
    concurrent: bool
    # True = the answer depends on the request alone (no model, no episode state), so several
    # server processes may serve it (BRAIN_WORKERS > 1).
    stateless: bool
    # Optional (default True): False = the answers never depend on the pixels (the adversarial brain).
    # Arm answers then say `"images_used": false`, and the cerebellum stops having frames rendered for
    # this brain (it sends the latest frames it has; docs/CONTRACTS.md, "Frames on demand").
    # looks_at_images: bool

    def load(self) -> None:
        """Heavy loading (weights); validation of settings happens in the constructor."""

    def infer(self, obs: Observation) -> Inference: ...

    def reset(self) -> None: ...

    def health(self) -> dict[str, Any]: ...


def finite(v: Any) -> float | None:
    try:
        f = float(v)
    except (TypeError, ValueError):
        return None
    return f if math.isfinite(f) else None
