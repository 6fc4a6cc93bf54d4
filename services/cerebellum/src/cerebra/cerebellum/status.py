"""The status hub: the latest snapshot of the loop and a bounded queue per watcher."""

from __future__ import annotations

import queue
import threading
from dataclasses import dataclass, field

from .scan import LidarReading
from .tasks import Task

WATCH_QUEUE_LEN = 256   # a watcher that falls this many ticks behind loses the oldest snapshots


@dataclass
class Snapshot:
    """What GetStatus / WatchStatus report; replaced (not mutated) after every tick."""

    instruction: str = ""
    instruction_id: str = ""
    instruction_set_at: float = 0.0
    lin: float = 0.0
    ang: float = 0.0
    source: str = "stop"
    reason: str = ""
    brain_latency_ms: float = 0.0
    brain_action_age_s: float = -1.0
    last_brain_error: str = ""
    lidar: LidarReading = LidarReading()
    control_hz: float = 10.0
    last_period_ms: float = 0.0
    last_compute_ms: float = 0.0
    overruns: int = 0
    ticks: int = 0
    sim_connected: bool = False
    observation_age_s: float = -1.0
    episode_id: str = ""
    sim_time: float = 0.0
    brain_model: str = ""
    queued_actions: int = 0
    brain_requests: int = 0
    brain_failures: int = 0
    lockstep: bool = False
    safety_scale: float = 1.0
    brain_outcomes: dict[str, int] = field(default_factory=dict)
    robot_kind: str = "mobile_base"
    last_action: tuple[float, ...] = ()          # the arm: the action vector sent last tick
    interventions: dict[str, int] = field(default_factory=dict)   # the arm: safety interventions by kind
    state_names: tuple[str, ...] = ()            # the arm: the latest state the loop saw
    state: tuple[float, ...] = ()
    task: Task | None = None                     # the current task (the latest, ended or not)


class WatcherLimitError(RuntimeError):
    """More watchers than the hub allows."""


class StatusHub:
    """Holds the latest snapshot and fans every new one out to the watchers' queues.

    `max_watchers` caps the number of queues (0 = no cap); `subscribe` beyond it raises
    WatcherLimitError.
    """

    def __init__(self, first: Snapshot, max_watchers: int = 0) -> None:
        self.latest = first
        self.max_watchers = max_watchers
        self._subs: list[queue.Queue[Snapshot]] = []
        self._lock = threading.Lock()

    def subscribe(self) -> queue.Queue[Snapshot]:
        q: queue.Queue[Snapshot] = queue.Queue(maxsize=WATCH_QUEUE_LEN)
        with self._lock:
            if self.max_watchers and len(self._subs) >= self.max_watchers:
                raise WatcherLimitError(f"at most {self.max_watchers} status watchers")
            self._subs.append(q)
        return q

    def unsubscribe(self, q: queue.Queue[Snapshot]) -> None:
        with self._lock:
            if q in self._subs:
                self._subs.remove(q)

    @property
    def watchers(self) -> int:
        with self._lock:
            return len(self._subs)

    def publish(self, snap: Snapshot) -> None:
        self.latest = snap
        with self._lock:
            subs = list(self._subs)
        for q in subs:
            _put_dropping_oldest(q, snap)


def _put_dropping_oldest(q: queue.Queue[Snapshot], snap: Snapshot) -> None:
    try:
        q.put_nowait(snap)
    except queue.Full:
        try:
            q.get_nowait()
            q.put_nowait(snap)
        except (queue.Empty, queue.Full):
            pass
