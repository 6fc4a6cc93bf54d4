"""Tasks: an instruction's lifecycle, `accepted -> running -> succeeded | failed | cancelled | interrupted`.

Pure state (frozen Task, `advance` / `ended`) plus TaskBook, which holds the current task and the
recent ones for one robot. One task at a time: a new instruction ends the current one `cancelled`,
"superseded by <id>". The loop ticks the current task with what it saw (TickFacts); a task the brain
says is done ends `succeeded`, one past its time limit `failed` ("time limit"). Ending a task never
moves the robot: the loop clears the instruction, so the robot stops (the mobile base) or holds (the arm).
Time limits and elapsed time run on the loop's clock (sim time in lockstep); the unix times are for humans.
"""

from __future__ import annotations

import math
import threading
from collections import deque
from collections.abc import Callable
from dataclasses import asdict, dataclass, fields, replace
from typing import Any

ACCEPTED, RUNNING, SUCCEEDED, FAILED, CANCELLED, INTERRUPTED = (
    "accepted", "running", "succeeded", "failed", "cancelled", "interrupted")
STATES = (ACCEPTED, RUNNING, SUCCEEDED, FAILED, CANCELLED, INTERRUPTED)
ACTIVE = frozenset({ACCEPTED, RUNNING})
OUTCOMES = (SUCCEEDED, FAILED, CANCELLED, INTERRUPTED)   # the states a task ends in
# Who ended a task (Task.done_by).
BY_BRAIN, BY_EMBODIMENT, BY_TIME_LIMIT, BY_USER, BY_RESTART = "brain", "embodiment", "time_limit", "user", "restart"
TIME_LIMIT = "time limit"
STOPPED = "stopped"
RESTARTED = "cerebellum restarted while the task ran"
MAX_TEXT = 200   # a brain's done reason or progress text is cut to this many characters


def superseded_by(new_id: str) -> str:
    return f"superseded by {new_id}"


@dataclass(frozen=True)
class Task:
    """One task; replaced (never mutated) on every change."""

    id: str
    text: str
    state: str = ACCEPTED
    reason: str = ""
    done_by: str = ""
    accepted_at: float = 0.0      # unix times, s (0 = not yet)
    started_at: float = 0.0
    ended_at: float = 0.0
    elapsed_s: float = 0.0        # loop-clock seconds spent running
    time_limit_s: float = 0.0     # 0 = none
    source: str = ""              # the latest tick's decision source
    distance_m: float = 0.0       # odometry path length since the task started
    brain_progress: str = ""
    ticks: int = 0
    last_clock: float | None = None                  # loop clock of the latest tick
    last_xy: tuple[float, float] | None = None       # odometry position at the latest tick

    @property
    def active(self) -> bool:
        return self.state in ACTIVE

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["last_xy"] = list(self.last_xy) if self.last_xy is not None else None
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Task:
        """A task from to_dict's output (unknown keys ignored); ValueError when it is not one."""
        if not isinstance(d, dict) or not isinstance(d.get("id"), str) or d.get("state") not in STATES:
            raise ValueError("not a task")
        names = {f.name for f in fields(cls)}
        kept = {k: v for k, v in d.items() if k in names}
        xy = kept.get("last_xy")
        kept["last_xy"] = (float(xy[0]), float(xy[1])) if isinstance(xy, list) and len(xy) == 2 else None
        return cls(**kept)


@dataclass(frozen=True)
class TickFacts:
    """What one control tick knows about the current task."""

    now: float                              # loop clock, s
    wall: float                             # unix time, s
    source: str = ""                        # the decision source of the latest tick
    xy: tuple[float, float] | None = None   # odometry position (None: the robot has none)
    done: str | None = None                 # the brain's done reason for this task (None: not done)
    progress: str = ""                      # the brain's latest progress text
    success: str | None = None              # the embodiment's own success check (None: not met / none)


def ended(task: Task, state: str, reason: str, done_by: str, wall: float) -> Task:
    """The task ended in `state` (an active task only; an ended one is returned as it is)."""
    if not task.active:
        return task
    return replace(task, state=state, reason=reason[:MAX_TEXT], done_by=done_by, ended_at=wall)


def advance(task: Task, f: TickFacts) -> Task:
    """One tick of an active task: accepted -> running on its first tick; feedback updated; then done
    (the brain's, or the embodiment's success check) -> succeeded, past the time limit -> failed."""
    if not task.active:
        return task
    if task.state == ACCEPTED:
        task = replace(task, state=RUNNING, started_at=f.wall)
    dt = 0.0 if task.last_clock is None else f.now - task.last_clock
    elapsed = task.elapsed_s + (dt if math.isfinite(dt) and dt > 0 else 0.0)   # a clock set back (a new episode) adds 0
    dist = task.distance_m
    if f.xy is not None and task.last_xy is not None and all(math.isfinite(v) for v in f.xy):
        dist += math.dist(task.last_xy, f.xy)
    xy = f.xy if f.xy is not None and all(math.isfinite(v) for v in f.xy) else task.last_xy
    task = replace(task, elapsed_s=elapsed, distance_m=dist, last_xy=xy, last_clock=f.now, ticks=task.ticks + 1,
                   source=f.source or task.source, brain_progress=(f.progress or task.brain_progress)[:MAX_TEXT])
    if f.done is not None:
        return ended(task, SUCCEEDED, f.done or "the brain said done", BY_BRAIN, f.wall)
    if f.success is not None:
        return ended(task, SUCCEEDED, f"embodiment success check: {f.success}", BY_EMBODIMENT, f.wall)
    if task.time_limit_s > 0 and elapsed >= task.time_limit_s - 1e-9:
        return ended(task, FAILED, TIME_LIMIT, BY_TIME_LIMIT, f.wall)
    return task


class TaskBook:
    """The current task and the recent ones of one robot (thread-safe: the gRPC threads start and
    cancel tasks, the loop thread ticks them). `on_change(task, previous)` is called (outside the
    lock) after each start, end or restore: the state file and the metrics hang on it."""

    def __init__(self, history: int = 20, on_change: Callable[[TaskBook, Task], None] | None = None) -> None:
        self.history = max(1, history)
        self._recent: deque[Task] = deque(maxlen=self.history)   # newest last; the current one included
        self._lock = threading.Lock()
        self._on_change = on_change

    @property
    def current(self) -> Task | None:
        with self._lock:
            return self._recent[-1] if self._recent else None

    def recent(self) -> list[Task]:
        """Newest first."""
        with self._lock:
            return list(reversed(self._recent))

    def get(self, ident: str) -> Task | None:
        with self._lock:
            return next((t for t in reversed(self._recent) if t.id == ident), None)

    def _set_current(self, task: Task) -> None:
        """Replace the current task (lock held)."""
        if self._recent:
            self._recent[-1] = task
        else:
            self._recent.append(task)

    def _notify(self, changed: list[Task]) -> None:
        if self._on_change is not None:
            for t in changed:
                self._on_change(self, t)

    def start(self, ident: str, text: str, time_limit_s: float, wall: float) -> Task:
        """A new task; the current one, if active, ends cancelled ("superseded by <ident>")."""
        changed = []
        with self._lock:
            cur = self._recent[-1] if self._recent else None
            if cur is not None and cur.active:
                old = ended(cur, CANCELLED, superseded_by(ident), BY_USER, wall)
                self._set_current(old)
                changed.append(old)
            task = Task(ident, text, accepted_at=wall, time_limit_s=max(0.0, time_limit_s))
            self._recent.append(task)
            changed.append(task)
        self._notify(changed)
        return task

    def cancel(self, reason: str, wall: float, done_by: str = BY_USER) -> Task | None:
        """End the current task cancelled; the task so ended (None when none was active)."""
        return self._end(None, CANCELLED, reason, done_by, wall)

    def _end(self, ident: str | None, state: str, reason: str, done_by: str, wall: float) -> Task | None:
        with self._lock:
            cur = self._recent[-1] if self._recent else None
            if cur is None or not cur.active or (ident is not None and cur.id != ident):
                return None
            task = ended(cur, state, reason, done_by, wall)
            self._set_current(task)
        self._notify([task])
        return task

    def tick(self, ident: str, facts: TickFacts) -> Task | None:
        """One tick of the task `ident` (the instruction the tick used): the task when it ended on this
        tick, else None. A tick on an instruction that is no longer the current task changes nothing."""
        with self._lock:
            cur = self._recent[-1] if self._recent else None
            if cur is None or cur.id != ident or not cur.active:
                return None
            task = advance(cur, facts)
            self._set_current(task)
            changed = task.state != cur.state
        if changed:
            self._notify([task])
        return None if task.active else task

    def restore(self, tasks: list[Task], wall: float) -> Task | None:
        """Tasks saved by an earlier run (oldest first): kept as the recent ones; an active one ends
        interrupted (it is never silently lost). The task so interrupted, or None."""
        with self._lock:
            self._recent.clear()
            self._recent.extend(tasks[-self.history:])
            cur = self._recent[-1] if self._recent else None
            if cur is None or not cur.active:
                return None
            task = ended(cur, INTERRUPTED, RESTARTED, BY_RESTART, wall)
            self._set_current(task)
        self._notify([task])
        return task
