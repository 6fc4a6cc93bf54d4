"""Bearer-token check and the per-client instruction rate limit."""

from __future__ import annotations

import hmac
import math
import time
from collections import OrderedDict


def token_matches(expected: str, authorization: str | None, query_token: str | None = None) -> bool:
    """Constant-time compare of `Authorization: Bearer <t>` (or, for reads, `?token=<t>`) to `expected`."""
    given = ""
    if authorization:
        scheme, _, value = authorization.strip().partition(" ")
        if scheme.lower() == "bearer":
            given = value.strip()
    if not given and query_token:
        given = query_token
    return hmac.compare_digest(given.encode(), expected.encode())


class RateLimiter:
    """Token bucket per client: `per_min` a minute on average, `burst` at once. per_min 0 = unlimited."""

    def __init__(self, per_min: float, burst: int, max_clients: int = 10_000) -> None:
        self.rate = per_min / 60.0
        self.burst = float(burst)
        self.max_clients = max_clients
        self._buckets: OrderedDict[str, tuple[float, float]] = OrderedDict()  # key -> (tokens, last monotonic)

    def acquire(self, key: str, now: float | None = None) -> float:
        """0.0 if allowed (one token taken), else the seconds until the next token."""
        if self.rate <= 0:
            return 0.0
        now = time.monotonic() if now is None else now
        tokens, last = self._buckets.pop(key, (self.burst, now))
        tokens = min(self.burst, tokens + (now - last) * self.rate)
        wait = 0.0
        if tokens >= 1.0:
            tokens -= 1.0
        else:
            wait = (1.0 - tokens) / self.rate
        self._buckets[key] = (tokens, now)
        while len(self._buckets) > self.max_clients:
            self._buckets.popitem(last=False)
        return wait


def retry_after_header(wait_s: float) -> str:
    return str(max(1, math.ceil(wait_s)))
