"""Frames on demand: which cameras each subscriber needs at a step, and so which the sim renders.

Pure (no MuJoCo, no gRPC): a `Demand` per subscriber (its StreamObservationsRequest), `plan` over
all of them for the observation about to be built. The sim renders a camera only when some
subscriber needs it at that step; state, scan and odometry go out at every step regardless.
"""

from __future__ import annotations

import re
from collections.abc import Iterable
from dataclasses import dataclass, field

from cerebra.v1 import sim_pb2

ALL = sim_pb2.FRAMES_ALL
NONE = sim_pb2.FRAMES_NONE
EVERY_N = sim_pb2.FRAMES_EVERY_N
ON_REQUEST = sim_pb2.FRAMES_ON_REQUEST
MODE_NAMES = {ALL: "all", NONE: "none", EVERY_N: "every_n", ON_REQUEST: "on_request"}
# Label values of the subscriber kind (bounded: a client cannot grow the metrics without limit).
KINDS = ("cerebellum", "gateway", "recorder", "eval", "bridge", "other", "unspecified")
_KIND = re.compile(r"[a-z_]{1,32}")


class DemandError(ValueError):
    """A subscription or frame request the sim cannot serve (INVALID_ARGUMENT)."""


def subscriber_kind(text: str) -> str:
    """The metrics label of a client's `subscriber_kind`."""
    if not text:
        return "unspecified"
    return text if _KIND.fullmatch(text) and text in KINDS else "other"


def _cameras(names: Iterable[str], known: tuple[str, ...]) -> frozenset[str]:
    """Named cameras checked against the robot's; none named = all of them."""
    names = list(names)
    unknown = [n for n in names if n not in known]
    if unknown:
        raise DemandError(f"unknown camera {unknown[0]!r}; this robot has {', '.join(known)}")
    return frozenset(names) if names else frozenset(known)


@dataclass
class Demand:
    """What one subscriber needs. `pending`: cameras asked for (RequestFrames) for the next step."""

    mode: int
    cameras: frozenset[str]
    every_n: int = 1
    kind: str = "unspecified"
    ident: str = ""
    pending: set[str] = field(default_factory=set)

    @property
    def takes_frames(self) -> bool:
        return self.mode != NONE

    def wanted(self, seq: int, first: bool) -> frozenset[str]:
        """Cameras this subscriber needs in observation `seq` (`first`: an episode's first).
        FRAMES_ALL's answer is "all", though the camera's own rate decides when it is rendered."""
        if self.mode == NONE:
            return frozenset()
        if self.mode == ALL or first:
            return self.cameras
        if self.mode == EVERY_N:
            return self.cameras if seq % self.every_n == 0 else frozenset()
        return frozenset(self.pending)


def demand_of(req: sim_pb2.StreamObservationsRequest, known: tuple[str, ...]) -> Demand:
    """The Demand of a subscription request (DemandError when it cannot be served)."""
    sub = req.frames
    mode = NONE if req.omit_image else sub.mode
    if mode not in MODE_NAMES:
        raise DemandError(f"unknown frames mode {mode}")
    if mode == EVERY_N and sub.every_n < 1:
        raise DemandError("frames.every_n must be 1 or more with FRAMES_EVERY_N")
    if mode == ON_REQUEST and not req.subscriber_id:
        raise DemandError("FRAMES_ON_REQUEST needs a subscriber_id (RequestFrames names it)")
    return Demand(mode, _cameras(sub.cameras, known), max(1, sub.every_n), subscriber_kind(req.subscriber_kind),
                  req.subscriber_id)


def ask(demand: Demand, cameras: Iterable[str], known: tuple[str, ...]) -> None:
    """RequestFrames: these cameras (none named = the subscription's) in the next observation."""
    names = _cameras(cameras, known) if list(cameras) else demand.cameras
    demand.pending |= names


@dataclass(frozen=True)
class Plan:
    """One observation's frames: `render` the cameras some subscriber asked for at this step;
    `rate` whether a FRAMES_ALL subscriber takes the cameras at their own rate; per subscriber, what it gets."""

    render: frozenset[str]
    rate: bool
    wanted: tuple[frozenset[str], ...]


def plan(demands: list[Demand], seq: int, first: bool, known: tuple[str, ...] = ()) -> Plan:
    """The plan of observation `seq` over every subscriber; consumes their pending requests. An
    episode's first observation renders every camera in `known` even for nobody, so a client that
    subscribes later (the page, idle lockstep) starts with a frame."""
    wanted = tuple(d.wanted(seq, first) for d in demands)
    render: set[str] = set(known) if first else set()
    for d, w in zip(demands, wanted, strict=True):
        if d.mode != ALL or first:
            render |= w
        d.pending.clear()
    return Plan(frozenset(render), any(d.mode == ALL for d in demands), wanted)


def with_frames(obs: sim_pb2.Observation, keep: frozenset[str]) -> sim_pb2.Observation:
    """`obs` with only the frames of the cameras in `keep` (the same message when it keeps all)."""
    names = {f.name for f in obs.frames} | ({obs.frame.name} if obs.HasField("frame") else set())
    if names <= keep:
        return obs
    out = sim_pb2.Observation()
    out.CopyFrom(obs)
    if out.HasField("frame") and out.frame.name not in keep:
        out.ClearField("frame")
    kept = [f for f in out.frames if f.name in keep]
    del out.frames[:]
    out.frames.extend(kept)
    return out
