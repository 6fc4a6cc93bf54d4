"""Does the image reach the model? A tiny request with and without an image must differ in prompt tokens."""

from __future__ import annotations

import base64
import functools
import logging
from dataclasses import dataclass
from typing import Literal

import cv2
import numpy as np

log = logging.getLogger("cerebra.brain.upstream")


@dataclass(frozen=True)
class ImageVerdict:
    outcome: Literal["passed", "dropped", "unknown"]
    reason: str


@functools.cache
def tiny_jpeg_b64() -> str:
    """A 64x64 JPEG (a white disc on grey): small, but a real image to every vision encoder."""
    img = np.full((64, 64, 3), 100, np.uint8)
    cv2.circle(img, (32, 32), 16, (255, 255, 255), -1)
    ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, 80])
    assert ok
    return base64.b64encode(buf.tobytes()).decode()


def compare_tokens(with_image: int | None, without_image: int | None, counter: str) -> ImageVerdict:
    """The verdict from the two prompt token counts (None: the server did not report one)."""
    if with_image is None or without_image is None:
        return ImageVerdict("unknown", f"the server reports no {counter}; cannot tell whether it sees images")
    if with_image <= without_image:
        return ImageVerdict("dropped", f"{counter} {with_image} with an image, {without_image} without: "
                                       "the server drops the image")
    return ImageVerdict("passed", f"{counter} {with_image} with an image, {without_image} without")


def token_count(data: object, *path: str) -> int | None:
    """An integer at `path` inside a JSON answer, or None."""
    for key in path:
        if not isinstance(data, dict):
            return None
        data = data.get(key)
    return data if isinstance(data, int) and not isinstance(data, bool) else None
