"""Keeping the brain cheap under load: refusals paced, backend health probes cached."""

from __future__ import annotations

import asyncio
import math
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from typing import Any


class HealthCache:
    """The backend's health(), probed at most once per `ttl_s` on a thread of its own (a probe of an
    upstream may block). A verdict younger than `ttl_s` is answered at once; an older one waits
    for a fresh probe (shared by every caller meanwhile), so no answer is more than `ttl_s` stale."""

    def __init__(self, probe: Callable[[], dict[str, Any]], ttl_s: float = 1.0) -> None:
        self.probe, self.ttl_s = probe, ttl_s
        self.value: dict[str, Any] | None = None
        self.at = -math.inf
        self.pending: asyncio.Future[dict[str, Any]] | None = None
        self.pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="brain-health")

    async def get(self) -> dict[str, Any]:
        if self.value is not None and time.monotonic() - self.at < self.ttl_s:
            return self.value
        if self.pending is None:
            self.pending = asyncio.get_running_loop().run_in_executor(self.pool, self._probe)
            self.pending.add_done_callback(self._done)
        return await asyncio.shield(self.pending)

    def _probe(self) -> dict[str, Any]:
        try:
            return dict(self.probe())
        except Exception as err:   # a health probe that fails says "not ready", it does not crash /health
            return {"ready": False, "health_error": f"{type(err).__name__}: {err}"}

    def _done(self, fut: asyncio.Future[dict[str, Any]]) -> None:
        self.pending = None
        if not fut.cancelled() and fut.exception() is None:
            self.value, self.at = fut.result(), time.monotonic()


class RefusalPacer:
    """Paces refusals (generic cell rate): `burst` are answered at once, beyond that at most `rate`
    a second, each later one after a wait (a timer, no CPU) of at most `max_wait_s`. A client that
    ignores Retry-After and retries in a tight loop then cannot take the CPU from admitted requests:
    the HTTP server's own work per request outweighs any admission check."""

    def __init__(self, rate: float, burst: int = 20, max_wait_s: float = 1.0) -> None:
        self.interval = 1.0 / rate if rate > 0 else 0.0
        self.tolerance = max(burst - 1, 0) * self.interval
        self.max_wait_s = max_wait_s
        self.tat = -math.inf   # theoretical arrival time of the next refusal

    def delay(self, now: float) -> float:
        """Seconds the refusal arriving `now` waits before it is sent."""
        if self.interval == 0.0:
            return 0.0
        tat = max(self.tat, now)
        wait = max(0.0, tat - self.tolerance - now)
        self.tat = min(tat + self.interval, now + self.tolerance + self.max_wait_s)
        return min(wait, self.max_wait_s)
