"""The shared facts and helpers: names derived from the proto, one robot spec, one polling helper."""

from __future__ import annotations

import socket

import pytest

from cerebra.common.net import free_port
from cerebra.common.polling import wait_until
from cerebra.common.robot import MOBILE_BASE
from cerebra.common.sources import SOURCE_NAMES, source_name, source_value
from cerebra.v1 import cerebellum_pb2


def test_source_names_follow_the_proto_enum_in_priority_order() -> None:
    assert SOURCE_NAMES == ("stop", "hard_avoid", "safety_slowdown", "brain", "fallback")
    for name in SOURCE_NAMES:
        assert source_name(source_value(name)) == name
    assert source_value("hard_avoid") == cerebellum_pb2.HARD_AVOID
    assert source_name(0) == "" and source_name(999) == ""
    with pytest.raises(ValueError):
        source_value("telepathy")


def test_mobile_base_footprint_fits_its_circumscribed_radius() -> None:
    fp = MOBILE_BASE.footprint
    corners = [(x, y) for x in (fp.x_min, fp.x_max) for y in (fp.y_min, fp.y_max)]
    assert max((x * x + y * y) ** 0.5 for x, y in corners) == pytest.approx(MOBILE_BASE.robot_radius, abs=1e-3)
    assert MOBILE_BASE.hard_avoid_m < MOBILE_BASE.reach_m < MOBILE_BASE.range_max


def test_free_port_can_be_bound() -> None:
    port = free_port()
    with socket.socket() as s:
        s.bind(("127.0.0.1", port))


def test_wait_until_returns_the_value_and_names_what_timed_out() -> None:
    calls = iter([0, None, "ready"])
    assert wait_until(lambda: next(calls), timeout_s=5, interval_s=0.001) == "ready"
    with pytest.raises(TimeoutError, match="the moon"):
        wait_until(lambda: False, timeout_s=0.01, what="the moon", interval_s=0.001)
    with pytest.raises(ZeroDivisionError):
        wait_until(lambda: 1 / 0, timeout_s=0.01)
    with pytest.raises(TimeoutError, match="ZeroDivisionError"):
        wait_until(lambda: 1 / 0, timeout_s=0.01, interval_s=0.001, swallow=True)


def test_metrics_server_logs_nothing_for_a_probe_that_resets_its_connection(capfd: pytest.CaptureFixture[str]) -> None:
    import struct
    import time

    from cerebra.common.metrics import MetricsServer

    server = MetricsServer("127.0.0.1", 0).start()
    try:
        for _ in range(3):
            with socket.create_connection(("127.0.0.1", server.port)) as s:
                s.sendall(b"GET /metrics HTTP/1.1\r\nHost: x\r\n\r\n")
                s.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))  # close = RST
        time.sleep(0.3)
        with socket.create_connection(("127.0.0.1", server.port)) as s:  # still serving
            s.sendall(b"GET /healthz HTTP/1.0\r\n\r\n")
            assert s.recv(100).startswith(b"HTTP/1.0 200")
    finally:
        server.stop()
    err = capfd.readouterr().err
    assert "Traceback" not in err and "ConnectionResetError" not in err


def test_every_backend_name_has_an_implementation_and_the_brain_accepts_it() -> None:
    from cerebra.brain.backends import names
    from cerebra.brain.settings import BrainSettings
    from cerebra.common.brains import BACKENDS

    assert set(names()) == set(BACKENDS)
    assert BrainSettings.model_validate({"backend": "nav"}).backend == "nav"
    with pytest.raises(ValueError, match="choose one of"):
        BrainSettings.model_validate({"backend": "telepathy"})
