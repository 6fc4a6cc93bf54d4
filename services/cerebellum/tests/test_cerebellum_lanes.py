"""Stop is never starved: whatever else is open on the same connection (status streams, reflection
streams, calls that send only their headers), Stop and the control calls answer, and every lane past
its cap answers RESOURCE_EXHAUSTED at once."""

from __future__ import annotations

import time

import grpc
import pytest
from cerebellum_procs import start_cerebellum

from cerebra.common.polling import wait_until
from cerebra.testsupport.floods import header_only, open_streams
from cerebra.v1 import cerebellum_pb2, cerebellum_pb2_grpc

SVC = "/cerebra.v1.Cerebellum/"
REFLECTION = "/grpc.reflection.v1alpha.ServerReflection/ServerReflectionInfo"


@pytest.fixture(scope="module")
def cb():
    """A cerebellum with no sim and no brain, the default 32 watchers."""
    p = start_cerebellum(None, None, "--robot", "mobile_base")
    yield p
    p.stop()


def stop_ms(stub: cerebellum_pb2_grpc.CerebellumStub) -> float:
    t0 = time.monotonic()
    stub.Stop(cerebellum_pb2.StopRequest(), timeout=2.0)
    return (time.monotonic() - t0) * 1000.0


def test_stop_answers_beside_32_watchers_and_8_reflection_streams_on_one_connection(cb):
    with grpc.insecure_channel(cb.target) as ch:
        stub = cerebellum_pb2_grpc.CerebellumStub(ch)
        with open_streams(ch, SVC + "WatchStatus", b"", 32) as watches:
            for w in watches:
                next(w)   # each one is open on the server
            with header_only(ch, REFLECTION, 8, streaming=True):
                time.sleep(0.3)
                ms = [stop_ms(stub) for _ in range(5)]
                assert stub.GetStatus(cerebellum_pb2.GetStatusRequest(), timeout=2.0).loop.ticks > 0
                print(f"Stop beside 32 watchers + 8 reflection streams: median {sorted(ms)[2]:.1f} ms")
                with pytest.raises(grpc.RpcError) as err:
                    next(stub.WatchStatus(cerebellum_pb2.WatchStatusRequest(), timeout=2.0))
                assert err.value.code() == grpc.StatusCode.RESOURCE_EXHAUSTED


@pytest.mark.parametrize("method,n", [("GetStatus", 45), ("SetInstruction", 45), ("Stop", 8)])
def test_header_only_calls_cannot_starve_stop(cb, method, n):
    with grpc.insecure_channel(cb.target) as ch:
        stub = cerebellum_pb2_grpc.CerebellumStub(ch)
        with header_only(ch, SVC + method, n) as flood:
            time.sleep(0.3)
            ms = [stop_ms(stub) for _ in range(5)]
            print(f"Stop beside {n} header-only {method}: median {sorted(ms)[2]:.1f} ms")
            if n > 32:   # past the control lane's cap: refused at once, not left to time out
                codes = wait_until(lambda: [c for c in flood.codes() if c is not None] or None, 5,
                                   what="refusals")
                assert set(codes) == {grpc.StatusCode.RESOURCE_EXHAUSTED}


@pytest.mark.parametrize("text,ident,what", [
    ("go\x00", "", "control character"), ("go \x1b[2J now", "", "control character"),
    ("go \u202e to", "", "bidirectional"), ("x" * 501, "", "at most 500"), ("   ", "", "empty"),
    ("go to the white cylinder", "i" * 3_500_000, "id must be"), ("go", "bad id!", "id must be"),
])
def test_set_instruction_applies_the_gateways_text_rule(cb, text, ident, what):
    stub = cerebellum_pb2_grpc.CerebellumStub(grpc.insecure_channel(cb.target))
    with pytest.raises(grpc.RpcError) as err:
        stub.SetInstruction(cerebellum_pb2.SetInstructionRequest(text=text, id=ident), timeout=5)
    assert err.value.code() == grpc.StatusCode.INVALID_ARGUMENT and what in err.value.details()
    assert len(err.value.details()) < 300
    st = stub.GetStatus(cerebellum_pb2.GetStatusRequest(), timeout=5)
    assert st.instruction == "" and st.instruction_id == ""
    ack = stub.SetInstruction(cerebellum_pb2.SetInstructionRequest(text=" go to the white cylinder ", id="a.b:c-1"),
                              timeout=5)
    assert (ack.text, ack.id) == ("go to the white cylinder", "a.b:c-1")
    stub.Stop(cerebellum_pb2.StopRequest(), timeout=5)


@pytest.mark.parametrize("method", ["SetInstruction", "GetStatus", "Stop", "WatchStatus"])
def test_undecodable_messages_get_invalid_argument_and_one_log_line(cb, method):
    garbage = b"\xff\xff\xff\xff\x0f"   # a field tag that cannot be
    before = len(cb.lines)
    with grpc.insecure_channel(cb.target) as ch:
        if method == "WatchStatus":
            call = ch.unary_stream(SVC + method, request_serializer=bytes, response_deserializer=bytes)
            with pytest.raises(grpc.RpcError) as err:
                next(call(garbage, timeout=5))
        else:
            call2 = ch.unary_unary(SVC + method, request_serializer=bytes, response_deserializer=bytes)
            with pytest.raises(grpc.RpcError) as err:
                call2(garbage, timeout=5)
        assert err.value.code() == grpc.StatusCode.INVALID_ARGUMENT, err.value
        cerebellum_pb2_grpc.CerebellumStub(ch).Stop(cerebellum_pb2.StopRequest(), timeout=5)   # still serving
    time.sleep(0.2)
    log = "".join(cb.lines[before:])
    assert "Traceback" not in log and log.count("undecodable request") == 1, log
