"""`cerebra send --wait`: follow a task (GET /tasks/{id}) until it ends; the exit code says how it ended.

0 succeeded; EXIT_TASK_FAILED (2) failed, cancelled or interrupted, with the reason. A gateway or
cerebellum that is down for a while (a restart) is waited for up to `grace_s`; after that the error is
the gateway client's own (1 refused, 3 unreachable).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

EXIT_SUCCEEDED, EXIT_TASK_FAILED = 0, 2
ACTIVE = ("accepted", "running")


def task_line(t: dict[str, Any]) -> str:
    """One line about a task: state, elapsed time, distance, and the reason once it has ended."""
    fb = t.get("feedback") or {}
    parts = [f"task {t.get('id')} {t.get('state')}", f"{float(t.get('elapsed_s') or 0.0):.1f} s"]
    if fb.get("distance_m"):
        parts.append(f"{float(fb['distance_m']):.2f} m driven")
    line = ", ".join(parts)
    if t.get("reason"):
        line += f": {t['reason']}" + (f" ({t['done_by']})" if t.get("done_by") else "")
    elif fb.get("brain_progress"):
        line += f" ({fb['brain_progress']})"
    return line


def exit_code(t: dict[str, Any]) -> int:
    return EXIT_SUCCEEDED if t.get("state") == "succeeded" else EXIT_TASK_FAILED


class TransientError(Exception):
    """A failed look at the task that may pass (the gateway or cerebellum restarting); wraps the real one."""

    def __init__(self, cause: Exception) -> None:
        super().__init__(str(cause))
        self.cause = cause


def wait_task(fetch: Callable[[], dict[str, Any]], on_change: Callable[[dict[str, Any]], None],
              poll_s: float = 0.5, grace_s: float = 30.0, clock: Callable[[], float] = time.monotonic,
              sleep: Callable[[float], None] = time.sleep) -> dict[str, Any]:
    """Poll `fetch` until the task is no longer active; `on_change(task)` on every change of state.
    `fetch` raises TransientError for a look that may succeed later: tolerated for `grace_s` in a row,
    then its cause is raised."""
    last_state: object = None
    failing_since: float | None = None
    while True:
        try:
            t = fetch()
        except TransientError as err:
            now = clock()
            failing_since = now if failing_since is None else failing_since
            if now - failing_since > grace_s:
                raise err.cause from None
            sleep(poll_s)
            continue
        failing_since = None
        if t.get("state") != last_state:
            last_state = t.get("state")
            on_change(t)
        if t.get("state") not in ACTIVE:
            return t
        sleep(poll_s)
