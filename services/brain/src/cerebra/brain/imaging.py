"""Image intake: base64 -> bytes, size from the header (before any decode), decode at reduced size; the
answer to an image whose pixels cannot be used."""

from __future__ import annotations

import binascii
import struct

import cv2
import numpy as np

from cerebra.brain.policy import Action, ActionVector, BadInputError, ImageError, Inference
from cerebra.common.arm import ARM

_REDUCED = {1: cv2.IMREAD_COLOR, 2: cv2.IMREAD_REDUCED_COLOR_2, 4: cv2.IMREAD_REDUCED_COLOR_4,
            8: cv2.IMREAD_REDUCED_COLOR_8}
# JPEG start-of-frame markers that carry the frame size (baseline, progressive, lossless, ...).
_SOF = {0xC0, 0xC1, 0xC2, 0xC3, 0xC5, 0xC6, 0xC7, 0xC9, 0xCA, 0xCB, 0xCD, 0xCE, 0xCF}


def b64_to_bytes(data: str) -> bytes:
    """Strict base64 (a `data:image/...;base64,` prefix is tolerated)."""
    if data.startswith("data:"):
        _, _, data = data.partition(",")
    try:
        raw = binascii.a2b_base64(data, strict_mode=True)
    except (binascii.Error, ValueError):
        raise BadInputError("image_b64 is not valid base64") from None
    if not raw:
        raise BadInputError("image_b64 is empty")
    return raw


def image_size(raw: bytes) -> tuple[str, int, int]:
    """(format, width, height) read from a JPEG or PNG header; ImageError for anything else."""
    if raw[:8] == b"\x89PNG\r\n\x1a\n":
        if len(raw) < 24 or raw[12:16] != b"IHDR":
            raise ImageError("image is a truncated PNG")
        w, h = struct.unpack(">II", raw[16:24])
        return "png", w, h
    if raw[:2] != b"\xff\xd8":
        raise ImageError("image is not a JPEG or PNG")
    i, n = 2, len(raw)
    while i + 4 <= n:
        if raw[i] != 0xFF:
            raise ImageError("image is a corrupt JPEG (bad marker)")
        marker = raw[i + 1]
        if marker == 0xFF:  # fill byte
            i += 1
            continue
        if marker in (0xD8, 0x01) or 0xD0 <= marker <= 0xD7:
            i += 2
            continue
        seg_len = struct.unpack(">H", raw[i + 2:i + 4])[0]
        if marker in _SOF:
            if i + 9 > n:
                break
            h, w = struct.unpack(">HH", raw[i + 5:i + 9])
            return "jpeg", w, h
        if marker == 0xDA or seg_len < 2:  # scan data before a frame header: not a valid JPEG
            break
        i += 2 + seg_len
    raise ImageError("image is a corrupt JPEG (no frame header)")


def check_image(raw: bytes, max_pixels: int) -> tuple[int, int]:
    """Validate the header and the pixel limit without decoding; returns (width, height)."""
    _, w, h = image_size(raw)
    if w == 0 or h == 0:
        raise ImageError("image has zero width or height")
    if w * h > max_pixels:
        raise ImageError(f"image is {w}x{h} = {w * h} pixels, over the limit of {max_pixels}")
    return w, h


def decode(raw: bytes, scale: int = 1) -> np.ndarray:
    """BGR image, optionally reduced 2/4/8x during decode (much cheaper than decode + resize)."""
    img = cv2.imdecode(np.frombuffer(raw, np.uint8), _REDUCED.get(scale, cv2.IMREAD_COLOR))
    if img is None:
        raise ImageError("image could not be decoded")
    return img


def unusable_image(err: ImageError, arm: bool) -> Inference:
    """The answer to a schema-valid request whose image cannot be used: the zero action (the base stands,
    the arm holds its pose) and `image_error` naming why. The schema cannot tell a decodable image from
    other base64, so this is no refusal; the cerebellum counts it as `bad_image` and does not act on it."""
    raw = f"image unusable: {err.detail}"
    extra = {"image_error": err.detail}
    if arm:
        return Inference([], raw=raw, extra=extra, vectors=[ActionVector(tuple(0.0 for _ in ARM.action_names))])
    return Inference([Action(0.0, 0.0)], raw=raw, extra=extra)
