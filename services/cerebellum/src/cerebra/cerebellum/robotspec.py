"""The robot the loop drives, from the sim's `GetRobotSpec` (asked once at start-up)."""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass

import grpc

from cerebra.v1 import sim_pb2, sim_pb2_grpc

log = logging.getLogger("cerebra.cerebellum.spec")

MOBILE_BASE_KIND, ARM_KIND = "mobile_base", "arm"
FIRST_BACKOFF_S, MAX_BACKOFF_S = 0.2, 5.0
CALL_TIMEOUT_S = 10.0


@dataclass(frozen=True)
class RobotSpec:
    """What the loop needs of the sim's RobotSpec; sizes and names come from here, nowhere else."""

    kind: str
    name: str
    action_names: tuple[str, ...]
    action_low: tuple[float, ...]
    action_high: tuple[float, ...]
    control_period_s: float
    state_names: tuple[str, ...]
    camera_names: tuple[str, ...]

    @property
    def action_dim(self) -> int:
        return len(self.action_names)

    @property
    def control_hz(self) -> float:
        return 1.0 / self.control_period_s


# What a sim older than GetRobotSpec, or `--robot mobile_base`, stands for (the base's facts: MOBILE_BASE).
MOBILE_SPEC = RobotSpec(MOBILE_BASE_KIND, "", ("linear_x", "angular_z"), (), (), 0.0, (), ())


def spec_from_proto(msg: sim_pb2.RobotSpec) -> RobotSpec:
    a = msg.action
    return RobotSpec(msg.kind, msg.name, tuple(a.names), tuple(a.low), tuple(a.high), a.control_period_s,
                     tuple(msg.state_names), tuple(c.name for c in msg.cameras))


def fetch_spec(addr: str, deadline_s: float = 300.0) -> RobotSpec:
    """Ask the sim at `addr`, waiting for it (UNAVAILABLE retried with backoff, up to `deadline_s`).
    UNIMPLEMENTED (a sim older than GetRobotSpec) counts as the mobile base. Other errors raise."""
    end = time.monotonic() + deadline_s
    backoff = FIRST_BACKOFF_S
    with grpc.insecure_channel(addr) as channel:
        stub = sim_pb2_grpc.SimStub(channel)
        while True:
            try:
                return spec_from_proto(stub.GetRobotSpec(sim_pb2.GetRobotSpecRequest(), timeout=CALL_TIMEOUT_S,
                                                         wait_for_ready=True))
            except grpc.RpcError as err:
                code = err.code() if isinstance(err, grpc.Call) else None
                if code == grpc.StatusCode.UNIMPLEMENTED:
                    return MOBILE_SPEC
                if code not in (grpc.StatusCode.UNAVAILABLE, grpc.StatusCode.DEADLINE_EXCEEDED) \
                        or time.monotonic() + backoff > end:
                    raise
                log.info("sim %s not answering GetRobotSpec (%s); retrying in %.1fs", addr, code, backoff)
            time.sleep(backoff)
            backoff = min(backoff * 2, MAX_BACKOFF_S)
