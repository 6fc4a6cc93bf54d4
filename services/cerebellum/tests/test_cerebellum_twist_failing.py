"""When twist sends keep failing (a sim that answers its stream but takes no twists), the status says
the sim is not reached: `sim_connected` false until a twist lands again."""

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
