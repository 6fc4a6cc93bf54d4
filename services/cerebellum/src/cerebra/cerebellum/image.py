"""Camera frame helpers: the dark-image test of the fallback and JPEG (re-)encoding for the brain."""

from __future__ import annotations

import cv2
import numpy as np

_JPEG_MAGIC = b"\xff\xd8"


def centre_grey_mean(data: bytes) -> float | None:
    """Mean grey level of the centre third (both axes) of an encoded frame; None when undecodable."""
    if not data:
        return None
    buf = np.frombuffer(data, dtype=np.uint8)
    img = cv2.imdecode(buf, cv2.IMREAD_REDUCED_GRAYSCALE_2)
    if img is None or img.size == 0:
        return None
    h, w = img.shape[:2]
    centre = img[h // 3: max(h // 3 + 1, 2 * h // 3), w // 3: max(w // 3 + 1, 2 * w // 3)]
    return float(centre.mean())


def jpeg_for_brain(data: bytes, quality: int = 80, force: bool = False) -> bytes | None:
    """The frame as JPEG: passed through when it already is one (unless forced), else re-encoded."""
    if not data:
        return None
    if data[:2] == _JPEG_MAGIC and not force:
        return data
    img = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_COLOR)
    if img is None:
        return None
    ok, enc = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    return enc.tobytes() if ok else None
