"""Brain action bookkeeping: the cached action / chunk queue with expiry, and the request schedule.

Pure (no IO, no clock of its own): every method takes `now` on the loop's clock
(monotonic seconds, or sim time in lockstep), so tests drive it by hand.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Protocol, Self


@dataclass(frozen=True)
class Cmd:
    """A velocity command (m/s, rad/s)."""

    lin: float
    ang: float

    @property
    def is_zero(self) -> bool:
        return self.lin == 0.0 and self.ang == 0.0

    @property
    def finite(self) -> bool:
        return math.isfinite(self.lin) and math.isfinite(self.ang)

    def mix(self, old: Cmd, w: float) -> Cmd:
        """w of this command and 1 - w of `old` (chunk blending)."""
        return Cmd(w * self.lin + (1 - w) * old.lin, w * self.ang + (1 - w) * old.ang)


ZERO = Cmd(0.0, 0.0)


@dataclass(frozen=True)
class Vec:
    """An action vector (the arm: RobotSpec.action.names order)."""

    values: tuple[float, ...]

    @classmethod
    def zeros(cls, dim: int) -> Vec:
        return cls((0.0,) * dim)

    @property
    def is_zero(self) -> bool:
        return all(v == 0.0 for v in self.values)

    @property
    def finite(self) -> bool:
        return all(math.isfinite(v) for v in self.values)

    def mix(self, old: Vec, w: float) -> Vec:
        """w of this vector and 1 - w of `old` (chunk blending)."""
        return Vec(tuple(w * a + (1 - w) * b for a, b in zip(self.values, old.values, strict=True)))


class Action(Protocol):
    """What the cache needs of an action: blending with an older one."""

    def mix(self, old: Self, w: float) -> Self: ...



@dataclass
class _Queued[A: Action]:
    cmd: A
    stamped_at: float
    expires_at: float


class ActionCache[A: Action]:
    """The brain's latest decision: one held action (reused every tick until stale) or a chunk queue.

    Every action is stamped with the capture time of the frame it was computed from
    (`captured_at`; the arrival time when not given), and ages from there. A single action
    is reused until captured + freshness. Chunk action i belongs to the slot starting at
    captured + i * dt and expires at captured + (i + 2) * dt (one slot of slack for tick
    jitter), never later than the freshness limit: the actions whose time passed while the
    brain was thinking are skipped (latency compensation).
    """

    def __init__(self, freshness_s: float, tick_s: float, overlap: str = "latest", blend_weight: float = 0.7):
        self.freshness_s = freshness_s
        self.tick_s = tick_s
        self.overlap = overlap
        self.blend_weight = blend_weight
        self._held: _Queued[A] | None = None
        self._queue: deque[_Queued[A]] = deque()
        self._chunk_len = 0

    def clear(self) -> None:
        self._held = None
        self._queue.clear()
        self._chunk_len = 0

    def put_single(self, cmd: A, now: float, captured_at: float | None = None) -> bool:
        """Hold one action. False when it is already past its freshness (the cache is left alone)."""
        born = now if captured_at is None else captured_at
        if born + self.freshness_s <= now:
            return False
        self.clear()
        self._held = _Queued(cmd, born, born + self.freshness_s)
        return True

    def put_chunk(self, cmds: list[A], dt: float | None, now: float, captured_at: float | None = None) -> int:
        """Queue a chunk's actions still due; overlap with the previous chunk's follows `overlap`.

        Returns how many were queued; 0 when the whole chunk came too late (the cache is left alone).
        """
        born = now if captured_at is None else captured_at
        dt = dt if dt and dt > 0 and math.isfinite(dt) else self.tick_s
        limit = born + self.freshness_s
        due = [(c, exp) for i, c in enumerate(cmds) if (exp := min(born + (i + 2) * dt, limit)) > now]
        if not due:
            return 0
        self._drop_expired(now)
        old = [q.cmd for q in self._queue]
        if self.overlap == "blend" and old:
            w = self.blend_weight
            due = [(c.mix(old[i], w) if i < len(old) else c, e) for i, (c, e) in enumerate(due)]
        self.clear()
        self._queue.extend(_Queued(c, born, e) for c, e in due)
        self._chunk_len = len(cmds)
        return len(due)

    def _drop_expired(self, now: float) -> None:
        while self._queue and self._queue[0].expires_at <= now:
            self._queue.popleft()
        if self._held and self._held.expires_at <= now:
            self._held = None

    def take(self, now: float) -> tuple[A, float] | None:
        """The action for this tick and its age (a chunk action is consumed), or None when nothing is fresh."""
        self._drop_expired(now)
        if self._queue:
            q = self._queue.popleft()
            return q.cmd, now - q.stamped_at
        if self._held:
            return self._held.cmd, now - self._held.stamped_at
        return None

    def queued(self) -> int:
        return len(self._queue)

    def refill_due(self, at: float, threshold: float, takes: int = 0) -> bool:
        """needs_refill as it will stand at `at`, `takes` actions taken before (the cache is left alone)."""
        if self._chunk_len == 0:
            return False
        left = sum(1 for q in self._queue if q.expires_at > at) - takes
        return left <= threshold * self._chunk_len

    def needs_refill(self, now: float, threshold: float) -> bool:
        """A chunk is being played and at most `threshold` of it is left."""
        if self._chunk_len == 0:
            return False
        self._drop_expired(now)
        return len(self._queue) <= threshold * self._chunk_len


class BrainSchedule:
    """When the next brain request may go out: rate, single flight and backoff."""

    def __init__(self, period_s: float, backoff_s: float):
        self.period_s = period_s
        self.backoff_s = backoff_s
        self.in_flight = False
        self.reset()

    def reset(self) -> None:
        """Next request due at once (new instruction or episode); a request in flight stays in flight."""
        self.next_due = -math.inf
        self._backoff_until = -math.inf

    def due(self, now: float, refill: bool = False) -> bool:
        if self.in_flight:
            return False
        return now >= self.next_due or (refill and now >= self._backoff_until)

    def due_by(self, at: float, refill: bool = False) -> bool:
        """A request may fall due by `at` (the one in flight, if any, answered by then)."""
        return at >= self.next_due or (refill and at >= self._backoff_until)

    def started(self, now: float) -> None:
        self.in_flight = True
        self.next_due = now + self.period_s

    def finished(self, now: float, ok: bool, keep_rate: bool = False) -> None:
        """A failure delays the next request by the backoff; `keep_rate` (the brain answered, but
        unusably) also keeps it no earlier than the rate allows, chunk refills included."""
        self.in_flight = False
        if not ok:
            retry = now + self.backoff_s
            if keep_rate:
                retry = max(retry, self.next_due)
            self._backoff_until = retry
            self.next_due = retry
