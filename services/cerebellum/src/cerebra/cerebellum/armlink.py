"""The arm's side of the sim connection: its observations (named frames, state, table contacts) and
`SendAction`. The stream thread, reconnects and the ordered sender are SimLink's and TwistSender's."""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import grpc

from cerebra.v1 import sim_pb2

from .actions import Vec
from .simlink import SimLink


@dataclass(frozen=True)
class ArmRecord:
    """One arm observation as the loop sees it."""

    seq: int
    episode_id: str
    sim_time: float
    recv_mono: float                       # time.monotonic() when it arrived
    frames: dict[str, bytes] = field(default_factory=dict)   # JPEG by camera name
    frame_stamp: float = 0.0               # sim time of the frames (the newest)
    state: tuple[float, ...] = ()
    state_names: tuple[str, ...] = ()
    table_contacts: tuple[str, ...] = ()

    def state_of(self, names: tuple[str, ...]) -> tuple[float, ...] | None:
        """The state values of `names`, in that order (None when one is missing)."""
        index = {n: i for i, n in enumerate(self.state_names)}
        if len(self.state) != len(self.state_names) or any(n not in index for n in names):
            return None
        return tuple(self.state[index[n]] for n in names)


def arm_record(obs: sim_pb2.Observation, t: float) -> ArmRecord:
    frames = {f.name: f.jpeg for f in obs.frames if f.name and f.jpeg}
    stamp = max((f.stamp for f in obs.frames), default=0.0)
    return ArmRecord(obs.seq, obs.episode_id, obs.sim_time, t, frames, stamp, tuple(obs.state.values),
                     tuple(obs.state.names), tuple(obs.table_contacts))


class ArmLink(SimLink[ArmRecord, Vec]):
    """SimLink decoding arm observations and sending action vectors."""

    def _record(self, obs: sim_pb2.Observation, t: float) -> ArmRecord:
        rec = arm_record(obs, t)
        frames, stamp = self.carry_frame(obs, rec.frames, rec.frame_stamp, bool(rec.frames))
        return rec if frames is rec.frames else replace(rec, frames=frames, frame_stamp=stamp)

    def arena(self, timeout_s: float, wait: bool = False) -> sim_pb2.Arena:
        """The sim's current arena (its ArmScene: the layer's geometry)."""
        return self._stub.GetArena(sim_pb2.GetArenaRequest(), timeout=timeout_s, wait_for_ready=wait)

    def send_command(self, cmd: Vec, timeout_s: float) -> object:
        return self._stub.SendAction(sim_pb2.ActionVector(values=list(cmd.values)), timeout=timeout_s)

    def send_command_async(self, cmd: Vec, timeout_s: float) -> grpc.Future:
        return self._stub.SendAction.future(sim_pb2.ActionVector(values=list(cmd.values)), timeout=timeout_s)
