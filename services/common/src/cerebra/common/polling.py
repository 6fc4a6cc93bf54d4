"""Wait for a condition: one polling helper for scripts, the CLI and tests."""

from __future__ import annotations

import os
import time
from collections.abc import Callable

SCALE_ENV = "CEREBRA_TEST_TIMEOUT_SCALE"


def deadline_scale() -> float:
    """The factor start-up and test deadlines are multiplied by: CEREBRA_TEST_TIMEOUT_SCALE (default 1; a
    loaded CI machine raises it). Not a setting of any service: it never changes what a service does."""
    raw = os.environ.get(SCALE_ENV, "")
    try:
        value = float(raw) if raw else 1.0
    except ValueError:
        raise ValueError(f"{SCALE_ENV}={raw!r} is not a number") from None
    if not value > 0:
        raise ValueError(f"{SCALE_ENV}={raw!r} must be > 0")
    return value


def wait_until[T](check: Callable[[], T], timeout_s: float = 10.0, what: str = "condition",
                  interval_s: float = 0.05, swallow: bool = False) -> T:
    """Poll `check` until it returns something truthy and return that.

    After `timeout_s` raise TimeoutError naming `what` (and the last exception when `swallow`
    let exceptions from `check` count as "not yet")."""
    deadline = time.monotonic() + timeout_s
    last_err: BaseException | None = None
    while True:
        try:
            value = check()
            if value:
                return value
        except Exception as err:
            if not swallow:
                raise
            last_err = err
        if time.monotonic() >= deadline:
            raise TimeoutError(f"timed out after {timeout_s:g}s waiting for {what}"
                               + (f" (last error: {last_err!r})" if last_err else ""))
        time.sleep(interval_s)
