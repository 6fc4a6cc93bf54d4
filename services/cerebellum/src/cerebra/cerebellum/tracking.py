"""Moving-obstacle tracking on the laser scan, pure: clusters, association, alpha-beta velocities.

Each scan is cut into clusters where neighbouring hits are far apart; the clusters' centroids
are moved into the odometry frame (so the robot's own motion drops out) and associated with the
previous ticks' tracks by nearest centroid within a gate. An alpha-beta filter estimates each
track's velocity. Walls are long clusters whose centroid slides with the viewpoint, so clusters
longer than `max_extent_m`, far ones and tracks with implausible speed count as static. A centroid
also slides when the viewpoint shows another face of a box or another piece of a partly hidden
wall, so a track is moving only when its surface moved too: the median distance of its hits to
the nearest hit of the scan `shift_window_s` earlier (odometry frame) must exceed `min_shift_m`.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from .pose import Pose

Floats = NDArray[np.float64]


@dataclass(frozen=True)
class TrackerConfig:
    gap_m: float = 0.12           # neighbouring hits farther apart than this (+ spacing) split clusters
    max_extent_m: float = 0.6     # longer clusters (walls) are static
    max_range_m: float = 2.0      # clusters whose nearest hit is farther are not tracked
    min_points: int = 3           # clusters of fewer hits (a grazing ray at a corner) are not tracked
    gate_m: float = 0.2           # association gate, centroid to predicted track position
    alpha: float = 0.5
    beta: float = 0.25
    min_hits: int = 3             # updates before a track's velocity is trusted
    min_speed: float = 0.05       # slower tracks are static (centroid jitter)
    max_speed: float = 0.4        # faster tracks are implausible (viewpoint artefacts)
    stale_s: float = 0.5          # a track not seen for this long is dropped
    shift_window_s: float = 1.0   # the surface of a moving track must have moved over this long
    min_shift_m: float = 0.04     # by at least this much (median of its hits to the old scan's nearest)


@dataclass(frozen=True)
class Clusters:
    """Clusters of one scan: centroids (robot frame), extent, nearest range, and each hit's cluster."""

    centroids: Floats              # (C, 2)
    extent: Floats                 # (C,) twice the farthest hit from the centroid
    count: NDArray[np.int64]       # (C,) hits
    nearest: Floats                # (C,)
    labels: NDArray[np.int64]      # (K,) cluster of each valid hit, in ray order (ScanView.points order)


@dataclass
class Track:
    x: float
    y: float
    vx: float = 0.0
    vy: float = 0.0
    t: float = 0.0
    hits: int = 1

    def predict(self, t: float) -> tuple[float, float]:
        dt = t - self.t
        return self.x + self.vx * dt, self.y + self.vy * dt


@dataclass(frozen=True)
class Motion:
    """The moving hits of one scan in the robot frame and their velocities (robot frame axes)."""

    points: Floats = field(default_factory=lambda: np.zeros((0, 2)))
    velocities: Floats = field(default_factory=lambda: np.zeros((0, 2)))

    @property
    def empty(self) -> bool:
        return self.points.shape[0] == 0


def segment(ranges: Floats, unit: Floats, gap_m: float) -> Clusters:
    """Cut a scan (cleaned ranges, inf = no hit; per-ray unit vectors) into runs of close hits."""
    n = ranges.shape[0]
    valid = np.isfinite(ranges)
    empty = Clusters(np.zeros((0, 2)), np.zeros(0), np.zeros(0, dtype=np.int64), np.zeros(0),
                     np.zeros(0, dtype=np.int64))
    if n == 0 or not valid.any():
        return empty
    r = np.where(valid, ranges, 0.0)
    pts = unit * r[:, None]
    prev = np.roll(pts, 1, axis=0)
    spacing = 2.0 * r * (2.0 * math.pi / n)
    near = np.hypot(pts[:, 0] - prev[:, 0], pts[:, 1] - prev[:, 1]) <= gap_m + spacing
    start = valid & ~(np.roll(valid, 1) & near)
    if not start.any():   # one closed ring of hits (a round room): nothing to track
        start[int(np.argmax(valid))] = True
    shift = int(np.argmax(start))   # rotate so that the first ray starts a cluster
    label_all = np.cumsum(np.roll(start, -shift)) - 1
    label_all = np.roll(label_all, shift)
    lab = label_all[valid].astype(np.int64)
    vp, vr = pts[valid], ranges[valid]
    c = int(lab.max()) + 1
    n_hits = np.bincount(lab, minlength=c)
    cnt = n_hits.astype(np.float64)
    cx = np.bincount(lab, weights=vp[:, 0], minlength=c) / cnt
    cy = np.bincount(lab, weights=vp[:, 1], minlength=c) / cnt
    nearest = np.full(c, np.inf)
    np.minimum.at(nearest, lab, vr)
    # Extent: the farthest hit of the cluster from its centroid, doubled (a chord for an arc or a line).
    d = np.hypot(vp[:, 0] - cx[lab], vp[:, 1] - cy[lab])
    far = np.zeros(c)
    np.maximum.at(far, lab, d)
    return Clusters(np.stack([cx, cy], axis=1), 2.0 * far, n_hits.astype(np.int64), nearest, lab)


def _motion(labels: NDArray[np.int64], pts: Floats, moving: list[tuple[int, float, float]], pose: Pose) -> Motion:
    """The hits of the moving clusters (label, vx, vy odometry frame) with their velocities in the robot frame."""
    if not moving:
        return Motion()
    vel = {lab: (vx, vy) for lab, vx, vy in moving}
    sel = np.isin(labels, list(vel))
    vw = np.array([vel[int(lab)] for lab in labels[sel]], dtype=np.float64).reshape(-1, 2)
    vx, vy = pose.vec_to_robot(vw[:, 0], vw[:, 1])
    return Motion(pts[sel], np.stack([vx, vy], axis=1))


class Tracker:
    """Tracks of the small clusters near the robot; `update` once per scan, `reset` per episode."""

    def __init__(self, cfg: TrackerConfig | None = None) -> None:
        self.cfg = cfg or TrackerConfig()
        self.tracks: list[Track] = []
        self.stamp: float | None = None
        self.history: deque[tuple[float, Floats]] = deque()   # (stamp, near hits in the odometry frame)

    def reset(self) -> None:
        self.tracks = []
        self.stamp = None
        self.history.clear()

    def update(self, ranges: Floats, unit: Floats, pose: Pose, stamp: float) -> Motion:
        """Digest one scan taken at `stamp` (sim time) from `pose`: the moving hits and their velocities."""
        c = self.cfg
        if self.stamp is not None and stamp <= self.stamp:
            if stamp < self.stamp:   # time went back (a new episode without a reset): start over
                self.reset()
            else:
                return Motion()      # the same scan again: nothing new to learn
        cl = segment(ranges, unit, c.gap_m)
        small = np.flatnonzero((cl.extent <= c.max_extent_m) & (cl.nearest <= c.max_range_m)
                               & (cl.count >= c.min_points))
        world = pose.to_world(cl.centroids[small]) if small.size else np.zeros((0, 2))
        self.tracks = [t for t in self.tracks if stamp - t.t <= c.stale_s]
        matched = self._associate(world, stamp)
        self.stamp = stamp
        valid = np.isfinite(ranges)
        pts = unit[valid] * ranges[valid][:, None]
        ref = self._reference(pose.to_world(pts[ranges[valid] <= c.max_range_m + 0.5]), stamp)
        if ref is None:
            return Motion()
        moving = [(int(small[j]), tr.vx, tr.vy) for j, tr in matched
                  if tr.hits >= c.min_hits and c.min_speed <= math.hypot(tr.vx, tr.vy) <= c.max_speed]
        moving = [m for m in moving if self._shifted(pose.to_world(pts[cl.labels == m[0]]), ref)]
        return _motion(cl.labels, pts, moving, pose)

    def _reference(self, world: Floats, stamp: float) -> Floats | None:
        """Remember this scan's near hits; the newest remembered scan at least shift_window_s old."""
        w = self.cfg.shift_window_s
        self.history.append((stamp, world))
        while len(self.history) > 1 and self.history[1][0] <= stamp - w + 1e-6:
            self.history.popleft()   # the second is old enough: the first is no longer needed
        first_t, first = self.history[0]
        return first if first_t <= stamp - w + 1e-6 and first.shape[0] else None

    def _shifted(self, world: Floats, ref: Floats) -> bool:
        """Whether a cluster's hits (odometry frame) lie off the old scan's surface."""
        d = np.hypot(world[:, None, 0] - ref[None, :, 0], world[:, None, 1] - ref[None, :, 1]).min(axis=1)
        return float(np.median(d)) > self.cfg.min_shift_m

    def _associate(self, world: Floats, stamp: float) -> list[tuple[int, Track]]:
        """Greedy nearest-centroid association; unmatched clusters start tracks. -> (cluster, its track)."""
        c = self.cfg
        out: list[tuple[int, Track]] = []
        free = list(range(len(self.tracks)))
        if self.tracks and world.shape[0]:
            pred = np.array([t.predict(stamp) for t in self.tracks])
            dist = np.hypot(world[:, None, 0] - pred[None, :, 0], world[:, None, 1] - pred[None, :, 1])
            for flat in np.argsort(dist, axis=None):
                j, k = divmod(int(flat), len(self.tracks))
                if dist[j, k] > c.gate_m:
                    break
                if k in free and all(j != m for m, _ in out):
                    free.remove(k)
                    out.append((j, self._filter(self.tracks[k], world[j], stamp)))
        seen = {j for j, _ in out}
        kept = [self.tracks[k] for k in range(len(self.tracks)) if k not in free]
        fresh = [(j, Track(float(world[j, 0]), float(world[j, 1]), t=stamp))
                 for j in range(world.shape[0]) if j not in seen]
        self.tracks = kept + [t for _, t in fresh] + [self.tracks[k] for k in free]
        return out

    def _filter(self, tr: Track, z: Floats, stamp: float) -> Track:
        """Alpha-beta update of a track with the measured centroid z at `stamp`."""
        c = self.cfg
        dt = stamp - tr.t
        if dt <= 0:
            return tr
        px, py = tr.predict(stamp)
        rx, ry = float(z[0]) - px, float(z[1]) - py
        tr.x, tr.y = px + c.alpha * rx, py + c.alpha * ry
        tr.vx += c.beta / dt * rx
        tr.vy += c.beta / dt * ry
        tr.t = stamp
        tr.hits += 1
        return tr
