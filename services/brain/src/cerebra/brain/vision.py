"""Find the white target cylinder in a camera frame with OpenCV.

"White" alone is not enough (walls, sky and floor can be bright), so a
candidate blob must also look like an upright cylinder seen from the side:
low saturation and high value, a filled, roughly rectangular silhouette with
near-constant width from row to row (vertical sides), not spanning the whole
image, and not a thin horizontal band.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

# Colour test (HSV, OpenCV scale: S and V in 0..255). Calibrated on sim frames (see tests).
WHITE_S_MAX = 50
# Tried in order: a light-grey wall behind the target can merge with it at the lowest level,
# a stricter level then separates the (brighter) cylinder.
WHITE_V_LEVELS = (165, 195, 225)
# Shape test.
MIN_AREA_FRAC = 0.0012   # of the image; ~23 px at 160x120 (a 0.2 m cylinder at ~3.5 m)
MIN_FILL = 0.62          # blob area / bounding-box area
MIN_ASPECT = 0.45        # bounding-box height / width
MAX_WIDTH_FRAC = 0.9     # wider than this is a wall or the floor
MAX_ROW_CV = 0.35        # coefficient of variation of the per-row width (vertical sides)
DARK_MEAN = 60           # centre-third grey mean below this = dark image (docs/CONTRACTS.md, dark-image fallback)


@dataclass(frozen=True)
class Target:
    cx: float        # horizontal centre, pixels in the analysed image
    width: float     # typical row width, pixels
    top: int
    bottom: int      # last row, pixels
    area: int
    img_w: int
    img_h: int

    @property
    def x_frac(self) -> float:
        """-1 (left edge) .. +1 (right edge)."""
        return (self.cx - self.img_w / 2) / (self.img_w / 2)

    @property
    def width_frac(self) -> float:
        return self.width / self.img_w

    @property
    def touches_bottom(self) -> bool:
        return self.bottom >= self.img_h - 2


_WHITE_HIGH = np.array((180, WHITE_S_MAX, 255), dtype=np.uint8)


def white_mask(hsv: np.ndarray, v_min: int) -> np.ndarray:
    return cv2.inRange(hsv, np.array((0, 0, v_min), dtype=np.uint8), _WHITE_HIGH)


def find_cylinder(bgr: np.ndarray, hsv: np.ndarray | None = None) -> Target | None:
    """The most cylinder-like white blob, or None (`hsv`: the frame already converted, if at hand)."""
    if hsv is None:
        hsv = cv2.cvtColor(bgr, cv2.COLOR_BGR2HSV)
    for v_min in WHITE_V_LEVELS:
        found, merged = _find_at(white_mask(hsv, v_min))
        if found is not None or not merged:
            return found  # a stricter level only helps when a big white blob failed the shape test
    return None


def _find_at(mask: np.ndarray) -> tuple[Target | None, bool]:
    """(best target, whether a big white blob failed the shape test).

    Plain Python over the few components' statistics (JPEG speckle makes many tiny blobs) and
    whole-array reductions for the survivors: NumPy's mean/std/median wrappers would cost more
    than the labelling itself at these sizes.
    """
    h, w = mask.shape[:2]
    min_area = MIN_AREA_FRAC * w * h
    if cv2.countNonZero(mask) < min_area:
        return None, False
    _, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    best: Target | None = None
    merged = False
    for i, (x0, y0, cw, ch, a) in enumerate(stats[1:].tolist(), start=1):
        if a < min_area:
            continue
        if cw > MAX_WIDTH_FRAC * w or (x0 == 0 and cw >= w) or a < MIN_FILL * cw * ch or ch < MIN_ASPECT * cw:
            merged = True
            continue
        # Per-row widths; an 8-connected blob has pixels in every row of its (tight) bounding box.
        rows = np.count_nonzero(labels[y0:y0 + ch, x0:x0 + cw] == i, axis=1)
        # Ignore the rounded top/bottom rows (ellipse caps) when checking for vertical sides.
        core = sorted(rows[len(rows) // 6: len(rows) - len(rows) // 6].tolist() if len(rows) >= 6 else rows.tolist())
        n = len(core)
        mean = sum(core) / n
        std = (sum((v - mean) ** 2 for v in core) / n) ** 0.5
        if mean <= 0 or std / mean > MAX_ROW_CV:
            merged = True
            continue
        median = (core[(n - 1) // 2] + core[n // 2]) / 2
        cand = Target(cx=x0 + cw / 2.0, width=float(median), top=y0, bottom=y0 + ch - 1, area=a, img_w=w, img_h=h)
        if best is None or cand.area > best.area:
            best = cand
    return best, merged


def is_dark(bgr: np.ndarray) -> bool:
    """Centre third of the image darker than DARK_MEAN (grey mean)."""
    h, w = bgr.shape[:2]
    centre = bgr[h // 3: 2 * h // 3, w // 3: 2 * w // 3]
    return float(centre.mean()) < DARK_MEAN
