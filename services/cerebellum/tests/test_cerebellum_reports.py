"""What the status and the outcomes say: twist sends that keep failing (a sim that answers its stream but takes
no twists) make `sim_connected` false until one lands; a stale answer quotes the limit it really passed."""

from __future__ import annotations

import grpc

from cerebra.cerebellum.actions import ZERO, Cmd
from cerebra.cerebellum.metrics import Metrics
from cerebra.cerebellum.simlink import TWIST_FAILING_AFTER, TwistSender


class Refused(grpc.RpcError):
    def code(self) -> grpc.StatusCode:
        return grpc.StatusCode.RESOURCE_EXHAUSTED


class Link:
    connected = True

    def __init__(self) -> None:
        self.fail = True

    def send_command(self, cmd: Cmd, timeout_s: float) -> object:
        if self.fail:
            raise Refused()
        return object()

    def send_command_async(self, cmd: Cmd, timeout_s: float) -> grpc.Future:
        raise NotImplementedError


def test_failing_twists_are_reported_until_one_lands():
    link = Link()
    sender = TwistSender(link, Metrics(), True, ZERO)
    for _ in range(TWIST_FAILING_AFTER - 1):
        assert not sender.send(Cmd(0.26, 0.0), 0.1)
    assert not sender.failing          # one or two lost twists: not yet
    assert not sender.send(Cmd(0.26, 0.0), 0.1)
    assert sender.failing
    link.fail = False
    assert sender.send(Cmd(0.26, 0.0), 0.1)
    assert not sender.failing


def test_a_stale_chunk_quotes_the_limit_it_passed_not_an_unexceeded_freshness():
    from cerebra.cerebellum.coordinator import stale_detail

    chunk = stale_detail(0.62, 1.0, 10, 0.05)     # the arm: 10 actions 0.05 s apart, 0.62 s late
    assert "freshness" not in chunk and "last of its 10 actions" in chunk and "0.55 s after the frame" in chunk
    single = stale_detail(1.3, 1.0)
    assert single == "stale: answer to a frame 1.30 s old (freshness 1 s)"
    assert "freshness 1 s" in stale_detail(1.3, 1.0, 10, 0.05)
