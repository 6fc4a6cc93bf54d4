"""Brain action bookkeeping: the cached action / chunk queue with expiry, and the request schedule.

Pure (no IO, no clock of its own): every method takes `now` on the loop's clock
(monotonic seconds, or sim time in lockstep), so tests drive it by hand.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass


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


ZERO = Cmd(0.0, 0.0)


@dataclass
class _Queued:
    cmd: Cmd
    received_at: float
    expires_at: float


class ActionCache:
    """The brain's latest decision: one held action (reused every tick until stale) or a chunk queue.

    Chunk actions are played one per tick from the time the chunk arrived; action i
    expires at received + (i + 2) * dt (one slot of slack for tick jitter), and never
    later than the freshness limit.
    """

    def __init__(self, freshness_s: float, tick_s: float, overlap: str = "latest", blend_weight: float = 0.7):
        self.freshness_s = freshness_s
        self.tick_s = tick_s
        self.overlap = overlap
        self.blend_weight = blend_weight
        self._held: _Queued | None = None
        self._queue: deque[_Queued] = deque()
        self._chunk_len = 0

    def clear(self) -> None:
        self._held = None
        self._queue.clear()
        self._chunk_len = 0

    def put_single(self, cmd: Cmd, now: float) -> None:
        self.clear()
        self._held = _Queued(cmd, now, now + self.freshness_s)

    def put_chunk(self, cmds: list[Cmd], dt: float | None, now: float) -> None:
        """Queue a chunk; overlap with queued actions of the previous chunk follows `overlap`."""
        if not cmds:
            return
        dt = dt if dt and dt > 0 and math.isfinite(dt) else self.tick_s
        self._drop_expired(now)
        old = [q.cmd for q in self._queue]
        if self.overlap == "blend" and old:
            w = self.blend_weight
            cmds = [Cmd(w * c.lin + (1 - w) * old[i].lin, w * c.ang + (1 - w) * old[i].ang) if i < len(old) else c
                    for i, c in enumerate(cmds)]
        self.clear()
        limit = now + self.freshness_s
        for i, c in enumerate(cmds):
            self._queue.append(_Queued(c, now, min(now + (i + 2) * dt, limit)))
        self._chunk_len = len(cmds)

    def _drop_expired(self, now: float) -> None:
        while self._queue and self._queue[0].expires_at <= now:
            self._queue.popleft()
        if self._held and self._held.expires_at <= now:
            self._held = None

    def take(self, now: float) -> tuple[Cmd, float] | None:
        """The action for this tick and its age (a chunk action is consumed), or None when nothing is fresh."""
        self._drop_expired(now)
        if self._queue:
            q = self._queue.popleft()
            return q.cmd, now - q.received_at
        if self._held:
            return self._held.cmd, now - self._held.received_at
        return None

    def queued(self) -> int:
        return len(self._queue)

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

    def started(self, now: float) -> None:
        self.in_flight = True
        self.next_due = now + self.period_s

    def finished(self, now: float, ok: bool) -> None:
        self.in_flight = False
        if not ok:
            self._backoff_until = now + self.backoff_s
            self.next_due = now + self.backoff_s
