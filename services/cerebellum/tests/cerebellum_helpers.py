"""Hand-built laser scans for the cerebellum tests: a tiny ray caster over segments and circles."""

from __future__ import annotations

import math

import numpy as np

from cerebra.cerebellum.scan import ScanView, digest_scan


def cast(segments=(), circles=(), n: int = 360, range_max: float = 3.5, range_min: float = 0.12) -> np.ndarray:
    """Ranges (robot frame, ray i at i degrees CCW from +x) to line segments ((x0,y0),(x1,y1)) and circles (x,y,r)."""
    out = np.full(n, np.inf)
    for i in range(n):
        a = 2 * math.pi * i / n
        dx, dy = math.cos(a), math.sin(a)
        best = math.inf
        for (x0, y0), (x1, y1) in segments:
            ex, ey = x1 - x0, y1 - y0
            den = dx * ey - dy * ex
            if abs(den) < 1e-12:
                continue
            t = (x0 * ey - y0 * ex) / den
            u = (x0 * dy - y0 * dx) / den
            if t > 0 and 0 <= u <= 1:
                best = min(best, t)
        for cx, cy, r in circles:
            b = dx * cx + dy * cy
            c = cx * cx + cy * cy - r * r
            disc = b * b - c
            if disc >= 0:
                t = b - math.sqrt(disc)
                if t > 0:
                    best = min(best, t)
        if best <= range_max:
            out[i] = max(best, range_min)
    return out


def view(segments=(), circles=(), stamp: float = 0.0) -> ScanView:
    r = cast(segments, circles)
    return digest_scan(r, 0.0, 2 * math.pi / 360, 0.12, 3.5, stamp)


def box(x0: float, y0: float, x1: float, y1: float):
    """The four sides of an axis-aligned box as segments."""
    return [((x0, y0), (x1, y0)), ((x1, y0), (x1, y1)), ((x1, y1), (x0, y1)), ((x0, y1), (x0, y0))]
