"""Keeping the brain cheap under load: refusals paced, backend health probes cached."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any


class HealthCache:
    """The backend's health(), called at most once per `ttl_s`: a verdict younger than that is
    reused. health() must be cheap (the upstream backends probe on a thread of their own and report
    its last result); it runs on the event loop, where a thread hop would cost more than the call."""

    def __init__(self, probe: Callable[[], dict[str, Any]], ttl_s: float = 1.0) -> None:
        self.probe, self.ttl_s = probe, ttl_s
        self.value: dict[str, Any] = {}
        self.at = -math.inf

    def get(self) -> dict[str, Any]:
        now = time.monotonic()
        if now - self.at >= self.ttl_s:
            try:
                self.value = dict(self.probe())
            except Exception as err:   # a health probe that fails says "not ready", it does not crash /health
                self.value = {"ready": False, "health_error": f"{type(err).__name__}: {err}"}
            self.at = now
        return self.value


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
