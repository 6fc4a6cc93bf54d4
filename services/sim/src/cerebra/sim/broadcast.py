"""Fan-out of observations to any number of subscribers: keep-latest (a slow reader only misses some),
or, for image-less subscribers of a backlog broadcaster (the lockstep sim's recorders), every one in order."""

from __future__ import annotations

import threading
from collections import deque

from cerebra.sim import metrics
from cerebra.v1 import sim_pb2


class Subscriber:
    """One client's mailbox: holds only the latest observation (a slow reader just misses some), or
    with `backlog`, up to that many unread ones (the oldest go first when it is full)."""

    def __init__(self, omit_image: bool, backlog: int = 0) -> None:
        self.omit_image = omit_image
        self._cond = threading.Condition()
        self._latest: sim_pb2.Observation | None = None
        self._queue: deque[sim_pb2.Observation] | None = deque(maxlen=backlog) if backlog > 0 else None
        self.closed = False

    def put(self, full: sim_pb2.Observation, bare: sim_pb2.Observation) -> None:
        with self._cond:
            obs = bare if self.omit_image else full
            if self._queue is not None:
                self._queue.append(obs)
            else:
                self._latest = obs
            self._cond.notify()

    def close(self) -> None:
        with self._cond:
            self.closed = True
            self._cond.notify()

    def get(self, timeout: float) -> sim_pb2.Observation | None:
        """The next observation not yet read, or None after `timeout` or once closed."""
        with self._cond:
            if self._queue is not None:
                if not self._queue and not self.closed:
                    self._cond.wait(timeout)
                return self._queue.popleft() if self._queue else None
            if self._latest is None and not self.closed:
                self._cond.wait(timeout)
            obs, self._latest = self._latest, None
            return obs


class Broadcaster:
    """`backlog` > 0: image-less subscribers get every observation, up to that many unread (recorders
    of a lockstep sim, which does not wait for them); the others keep only the latest."""

    def __init__(self, backlog: int = 0) -> None:
        self.backlog = backlog
        self._lock = threading.Lock()
        self._subs: set[Subscriber] = set()
        self._latest: tuple[sim_pb2.Observation, sim_pb2.Observation] | None = None
        self.closed = False

    def subscribe(self, omit_image: bool) -> Subscriber:
        """A new subscriber starts with the latest observation, so lockstep clients can act at once."""
        sub = Subscriber(omit_image, self.backlog if omit_image else 0)
        with self._lock:
            if self.closed:
                sub.close()
            self._subs.add(sub)
            if self._latest is not None:
                sub.put(*self._latest)
            metrics.SUBSCRIBERS.set(len(self._subs))
        return sub

    def unsubscribe(self, sub: Subscriber) -> None:
        with self._lock:
            self._subs.discard(sub)
            metrics.SUBSCRIBERS.set(len(self._subs))

    def publish(self, full: sim_pb2.Observation) -> None:
        bare = sim_pb2.Observation()
        bare.CopyFrom(full)
        bare.ClearField("frame")
        bare.ClearField("frames")   # omit_image subscribers go without the named frames too
        with self._lock:
            self._latest = (full, bare)
            for sub in self._subs:
                sub.put(full, bare)

    def close(self) -> None:
        with self._lock:
            self.closed = True
            for sub in self._subs:
                sub.close()
