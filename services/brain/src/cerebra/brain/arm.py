"""The arm's /act requests (shapes in cerebra.brain.schemas; docs/CONTRACTS.md, "Brain: the arm's /act"):
the checks that turn a wrong request into a 422 naming what is wrong, and the 7-D answer vector.

Which request shape a brain serves follows its backend (`Policy.robots`, default the mobile base
only): a brain serving both tells them apart by the image field (`image_b64` = mobile, `images` = arm).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from typing import Any

import cv2

from cerebra.brain import imaging
from cerebra.brain.policy import BadInputError, BrainError, ImageError, Observation
from cerebra.brain.schemas import ArmActRequest
from cerebra.common.arm import ARM

MOBILE = "mobile_base"
ARM_KIND = ARM.kind


class ArmInputError(BrainError):
    """The arm request does not fit what this brain's policy takes (422, the message names it)."""

    status = 422


def request_shape(body: Any, robots: tuple[str, ...]) -> str:
    """Which shape to validate a parsed body as: the only one served, else by its image field."""
    if len(robots) == 1:
        return robots[0]
    if isinstance(body, dict) and "images" in body and "image_b64" not in body:
        return ARM_KIND
    return MOBILE


def check_state(req: ArmActRequest) -> None:
    """NaN/inf and misnamed state values are a 422 naming them (the length is the schema's)."""
    for i, v in enumerate(req.state):
        if not math.isfinite(v):
            raise ArmInputError(f"state[{i}] ({ARM.state_names[i]}) is {v!r}, not a finite number")
    if req.state_names is not None and list(req.state_names) != list(ARM.state_names):
        raise ArmInputError(f"state_names {req.state_names} are not the arm's ({', '.join(ARM.state_names)})")


@dataclass(frozen=True)
class CameraNeed:
    """A camera the policy takes: its request name and the (height, width) it must have (None = any)."""

    name: str
    size: tuple[int, int] | None = None


def check_images(names: list[str], needs: list[CameraNeed]) -> None:
    """Unknown or missing camera names are a 422 naming them."""
    unknown = sorted(set(names) - set(ARM.camera_names))
    if unknown:
        raise ArmInputError(f"images: unknown camera {', '.join(unknown)} (the arm's cameras: "
                            f"{', '.join(ARM.camera_names)})")
    missing = [n.name for n in needs if n.name not in names]
    if missing:
        raise ArmInputError(f"images: {', '.join(missing)} missing; the policy takes "
                            f"{', '.join(n.name for n in needs)} (got {', '.join(names)})")


def check_size(name: str, width: int, height: int, need: CameraNeed, feature: str = "") -> tuple[int, int] | None:
    """The (width, height) to shrink the image to, None when it fits as sent.

    An image larger than the policy's input by the same factor in both directions is shrunk with area
    interpolation, exactly as `cerebra record --image-size` stored the training frames, so a policy
    trained on 64x64 frames of a 128x128 camera serves from that camera. Any other size is a 422:
    another aspect ratio would distort the scene, and a smaller image would invent detail.
    """
    if need.size is None or (height, width) == need.size:
        return None
    h, w = need.size
    if height > h and width > w and height * w == width * h:
        return w, h
    where = f" ({feature})" if feature else ""
    raise ArmInputError(f"images.{name} is {width}x{height}, the policy{where} takes {w}x{h} "
                        f"(or a larger image of the same aspect ratio, shrunk to it)")


def vector(values: Any) -> tuple[float, ...]:
    """A 7-D arm action clipped to [-1, 1] (ARM.action_low/high)."""
    return tuple(max(lo, min(hi, float(v))) for v, lo, hi in zip(values, ARM.action_low, ARM.action_high,
                                                                  strict=True))


def peek(body: bytes) -> Any:
    """The parsed body, to tell the request shapes apart (None when it is not JSON: validation says why)."""
    try:
        return json.loads(body)
    except ValueError:
        return None


def _image_bytes(name: str, b64: str) -> bytes:
    try:
        return imaging.b64_to_bytes(b64)
    except BadInputError as err:
        raise BadInputError(f"images.{name}: {err.detail}") from None


def observation(req: ArmActRequest, needs: list[CameraNeed], max_pixels: int) -> Observation:
    """The arm request checked (state, camera names and sizes: 422s naming them) and decoded (BGR)."""
    check_state(req)
    check_images(list(req.images), needs)
    sizes = {n.name: n for n in needs}
    raws: dict[str, bytes] = {}
    images: dict[str, Any] = {}
    for name, b64 in req.images.items():
        raw = _image_bytes(name, b64)
        try:
            width, height = imaging.check_image(raw, max_pixels)
        except ImageError as err:
            raise ImageError(f"images.{name}: {err.detail}") from None
        shrink = check_size(name, width, height, sizes[name]) if name in sizes else None
        try:
            bgr = imaging.decode(raw)
        except ImageError as err:
            raise ImageError(f"images.{name}: {err.detail}") from None
        raws[name], images[name] = raw, bgr if shrink is None else cv2.resize(bgr, shrink, interpolation=cv2.INTER_AREA)
    return Observation(instruction=req.instruction, jpeg=b"", image_b64="", timestamp=req.timestamp,
                       images=raws, images_bgr=images, state=list(req.state),
                       state_names=list(req.state_names or ARM.state_names))
