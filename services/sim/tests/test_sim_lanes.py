"""The sim caps its streams and unary calls (RESOURCE_EXHAUSTED beyond), and keeps the twist path on a
lane of its own: idle observation streams and header-only calls never block SendTwist, and a flood
on the twist lane never blocks GetArena or GetGroundTruth."""

from __future__ import annotations

import time

import grpc
import pytest

from cerebra.common.polling import wait_until
from cerebra.sim.server import MAX_OBS_STREAMS
from cerebra.testsupport.floods import header_only, open_streams
from cerebra.v1 import sim_pb2, sim_pb2_grpc

SVC = "/cerebra.v1.Sim/"
RESOURCE_EXHAUSTED = grpc.StatusCode.RESOURCE_EXHAUSTED


def refused(streams) -> int:
    n = 0
    for s in streams:
        try:
            next(s)
        except grpc.RpcError as err:
            assert err.code() == RESOURCE_EXHAUSTED, err
            n += 1
    return n


@pytest.mark.parametrize("flooded", ["GetArena", "SendTwist"])
def test_70_idle_streams_and_70_header_only_calls_leave_the_other_lanes_answering(realtime_sim, flooded):
    with grpc.insecure_channel(realtime_sim.target) as ch:
        stub = sim_pb2_grpc.SimStub(ch)
        omit = sim_pb2.StreamObservationsRequest(omit_image=True).SerializeToString()
        with open_streams(ch, SVC + "StreamObservations", omit, 70) as streams:
            assert refused(streams) == 70 - MAX_OBS_STREAMS
            with header_only(ch, SVC + flooded, 70) as flood:
                codes = wait_until(lambda: (c := [x for x in flood.codes() if x is not None]) and c, 5,
                                   what="refusals beyond the lane's cap")
                assert set(codes) == {RESOURCE_EXHAUSTED}
                t0 = time.monotonic()
                if flooded == "SendTwist":
                    assert stub.GetArena(sim_pb2.GetArenaRequest(), timeout=2.0).episode_id
                    stub.GetGroundTruth(sim_pb2.GetGroundTruthRequest(), timeout=2.0)
                else:
                    stub.SendTwist(sim_pb2.Twist(linear_x=0.0, angular_z=0.0), timeout=2.0)
                print(f"{flooded} flooded: the other lane answered in {(time.monotonic() - t0) * 1000:.1f} ms")
    # Every slot comes back once the streams are gone.
    stub = realtime_sim.stub()
    assert wait_until(lambda: next(stub.StreamObservations(sim_pb2.StreamObservationsRequest(omit_image=True),
                                                           timeout=5)), 10, what="a stream slot", swallow=True)


def test_a_huge_unknown_scenario_name_is_refused_without_being_echoed(realtime_sim):
    stub = realtime_sim.stub()
    with pytest.raises(grpc.RpcError) as err:
        stub.Reset(sim_pb2.ResetRequest(scenario="x" * 100_000), timeout=5)
    assert err.value.code() == grpc.StatusCode.INVALID_ARGUMENT
    assert "100000 characters" in err.value.details() and len(err.value.details()) < 300
    with pytest.raises(grpc.RpcError) as err:
        stub.Reset(sim_pb2.ResetRequest(scenario="no\x1b[2Jsuch"), timeout=5)
    assert err.value.code() == grpc.StatusCode.INVALID_ARGUMENT and "\x1b" not in err.value.details()
    assert stub.GetArena(sim_pb2.GetArenaRequest(), timeout=5).episode_id   # the connection still serves
