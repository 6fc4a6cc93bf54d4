"""Does the image reach the model? Three tiny requests: text only, with a small JPEG, with a large
JPEG of the same 64x64 pixels. A vision encoder's token count depends on the pixels only, so both
images add the same number of tokens; a server that drops the image adds none, and one that pastes
the data URL into the prompt as text (a text-only chat template) adds tokens in proportion to its
length, so the large file costs more than the small one."""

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
def tiny_jpeg_b64(noisy: bool = False) -> str:
    """A 64x64 JPEG: a white disc on grey (under 1 kB), or the same with noise (several kB)."""
    if noisy:
        img: np.ndarray = np.random.default_rng(0).integers(0, 256, (64, 64, 3), dtype=np.uint8)
    else:
        img = np.full((64, 64, 3), 100, np.uint8)
        cv2.circle(img, (32, 32), 16, (255, 255, 255), -1)
    ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, 95 if noisy else 60])
    assert ok
    return base64.b64encode(buf.tobytes()).decode()


def compare_tokens(text: int | None, small: int | None, large: int | None, counter: str) -> ImageVerdict:
    """The verdict from the prompt token counts without an image, with the small and the large one
    (None: the server did not report a count)."""
    if text is None or small is None or large is None:
        return ImageVerdict("unknown", f"the server reports no {counter}; cannot tell whether it sees images")
    seen = f"{counter} {text} without an image, {small} and {large} with two images of the same size"
    if small <= text or large <= text:
        return ImageVerdict("dropped", f"{seen}: the server drops the image")
    if large != small:
        return ImageVerdict("dropped", f"{seen}: the image is read as text (its data URL in the prompt)")
    return ImageVerdict("passed", seen)


def token_count(data: object, *path: str) -> int | None:
    """An integer at `path` inside a JSON answer, or None."""
    for key in path:
        if not isinstance(data, dict):
            return None
        data = data.get(key)
    return data if isinstance(data, int) and not isinstance(data, bool) else None
