"""Keep-latest fan-out of observations to any number of subscribers (a slow reader only misses some)."""

from __future__ import annotations

import threading

from cerebra.sim import metrics
from cerebra.v1 import sim_pb2


class Subscriber:
    """One client's mailbox: holds only the latest observation (a slow reader just misses some)."""

    def __init__(self, omit_image: bool) -> None:
        self.omit_image = omit_image
        self._cond = threading.Condition()
        self._latest: sim_pb2.Observation | None = None
        self.closed = False

    def put(self, full: sim_pb2.Observation, bare: sim_pb2.Observation) -> None:
        with self._cond:
            self._latest = bare if self.omit_image else full
            self._cond.notify()

    def close(self) -> None:
        with self._cond:
            self.closed = True
            self._cond.notify()

    def get(self, timeout: float) -> sim_pb2.Observation | None:
        """The next observation not yet read, or None after `timeout` or once closed."""
        with self._cond:
            if self._latest is None and not self.closed:
                self._cond.wait(timeout)
            obs, self._latest = self._latest, None
            return obs


class Broadcaster:
    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._subs: set[Subscriber] = set()
        self._latest: tuple[sim_pb2.Observation, sim_pb2.Observation] | None = None
        self.closed = False

    def subscribe(self, omit_image: bool) -> Subscriber:
        """A new subscriber starts with the latest observation, so lockstep clients can act at once."""
        sub = Subscriber(omit_image)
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
