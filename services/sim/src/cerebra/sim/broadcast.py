"""Fan-out of observations to any number of subscribers: keep-latest (a slow reader only misses some),
or, for image-less subscribers of a backlog broadcaster (the lockstep sim's recorders), every one in order.

Each subscriber says which frames it needs (frames.py); the engine asks `plan` which cameras to
render for the observation it is about to build, and `publish` hands every subscriber that
observation with just the frames it asked for.
"""

from __future__ import annotations

import threading
from collections import deque
from collections.abc import Iterable

from cerebra.sim import frames, metrics
from cerebra.sim.frames import Demand, Plan
from cerebra.v1 import sim_pb2


def legacy_demand(omit_image: bool) -> Demand:
    """The demand of an old-style subscription: every frame, or (omit_image) none."""
    return Demand(frames.NONE if omit_image else frames.ALL, frozenset())


class Subscriber:
    """One client's mailbox: holds only the latest observation (a slow reader just misses some), or
    with `backlog`, up to that many unread ones (the oldest go first when it is full)."""

    def __init__(self, demand: Demand | bool, backlog: int = 0) -> None:
        self.demand = demand if isinstance(demand, Demand) else legacy_demand(demand)
        self._cond = threading.Condition()
        self._latest: sim_pb2.Observation | None = None
        self._queue: deque[sim_pb2.Observation] | None = deque(maxlen=backlog) if backlog > 0 else None
        self.closed = False

    @property
    def omit_image(self) -> bool:
        return not self.demand.takes_frames

    def put(self, obs: sim_pb2.Observation) -> None:
        with self._cond:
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
    of a lockstep sim, which does not wait for them); the others keep only the latest. `cameras`:
    the robot's camera names (a subscription naming another is refused; empty: not checked)."""

    def __init__(self, backlog: int = 0, cameras: Iterable[str] = ()) -> None:
        self.backlog = backlog
        self.cameras = tuple(cameras)
        self._lock = threading.Lock()
        self._subs: dict[Subscriber, None] = {}   # insertion-ordered set
        self._latest: sim_pb2.Observation | None = None
        # The latest rendered frame of each camera, and whether it came in `frame` (else in `frames`).
        self._frames: dict[str, tuple[sim_pb2.CameraFrame, bool]] = {}
        self._planned: dict[Subscriber, frozenset[str]] | None = None   # the plan of the observation being built
        self.closed = False

    def demand(self, req: sim_pb2.StreamObservationsRequest) -> Demand:
        """The Demand of a subscription request (frames.DemandError when it cannot be served)."""
        return frames.demand_of(req, self.cameras or tuple(req.frames.cameras))

    def subscribe(self, demand: Demand | bool) -> Subscriber:
        """A new subscriber starts with the latest observation (with the latest frame of each camera
        when it takes frames), so lockstep clients can act at once."""
        d = demand if isinstance(demand, Demand) else legacy_demand(demand)
        if not d.cameras:
            d.cameras = frozenset(self.cameras)
        sub = Subscriber(d, self.backlog if not d.takes_frames else 0)
        with self._lock:
            if self.closed:
                sub.close()
            self._subs[sub] = None
            if self._latest is not None:
                sub.put(self._first_for(sub))
            metrics.SUBSCRIBERS.set(len(self._subs))
        return sub

    def _first_for(self, sub: Subscriber) -> sim_pb2.Observation:
        obs = self._latest
        assert obs is not None
        keep = sub.demand.cameras if sub.demand.takes_frames else frozenset()
        out = frames.with_frames(obs, frozenset())
        latest = {n: fs for n, fs in self._frames.items() if n in keep}
        if not latest:
            return out
        if out is obs:
            out = sim_pb2.Observation()
            out.CopyFrom(obs)
        for frame, single in latest.values():
            if single:   # the mobile base's one camera goes in `frame`
                out.frame.CopyFrom(frame)
            else:
                out.frames.append(frame)
        return out

    def unsubscribe(self, sub: Subscriber) -> None:
        with self._lock:
            self._subs.pop(sub, None)
            if self._planned is not None:
                self._planned.pop(sub, None)
            metrics.SUBSCRIBERS.set(len(self._subs))

    def request_frames(self, ident: str, cameras: Iterable[str]) -> int:
        """RequestFrames: the next observation carries `cameras` for subscriber `ident`. Returns how many
        subscribers have that id (0: none); frames.DemandError for an unknown camera."""
        names = list(cameras)
        with self._lock:
            found = [s for s in self._subs if s.demand.ident == ident and s.demand.takes_frames]
            for s in found:
                frames.ask(s.demand, names, self.cameras or tuple(names))
        return len(found)

    def kind_of(self, ident: str) -> str:
        """The subscriber kind of the subscriber `ident` ("other" when there is none)."""
        with self._lock:
            return next((s.demand.kind for s in self._subs if s.demand.ident == ident), "other")

    def plan(self, seq: int, first: bool) -> Plan:
        """Which cameras to render for observation `seq` (`first`: an episode's first); publish() then
        gives each of these subscribers what it needed."""
        with self._lock:
            subs = list(self._subs)
            p = frames.plan([s.demand for s in subs], seq, first, self.cameras)
            self._planned = dict(zip(subs, p.wanted, strict=True))
        return p

    def publish(self, full: sim_pb2.Observation) -> None:
        """Hand `full` (the frames rendered for it) to every subscriber, each with the frames it needs:
        those planned for it; a subscriber that came since gets what it wants now (its requests wait for
        the next plan). Without a plan (a robot whose frames come anyway: the bridge), each gets what it
        wants now and its requests are used up."""
        rendered = [(f, False) for f in full.frames]
        if full.HasField("frame") and full.frame.jpeg:
            rendered.append((full.frame, True))
        with self._lock:
            planned, self._planned = self._planned, None
            self._latest = full
            for f, single in rendered:
                self._frames[f.name] = (f, single)
            views: dict[frozenset[str], sim_pb2.Observation] = {}
            for sub in self._subs:
                keep = planned.get(sub) if planned is not None else None
                if keep is None:
                    keep = sub.demand.wanted(full.seq, False)
                    if planned is None:
                        sub.demand.pending.clear()
                view = views.get(keep)
                if view is None:
                    view = views[keep] = frames.with_frames(full, keep)
                sub.put(view)

    def close(self) -> None:
        with self._lock:
            self.closed = True
            for sub in self._subs:
                sub.close()
