"""`cerebra status`: brain request outcomes and the gateway's firing alerts on the screen.

The gateway's `GET /alerts` is stood in for by a loopback HTTP server answering what the gateway
documents ({"alerts": [{"name", "severity", "summary", "since"}]}), or 404 like a gateway without it."""

from __future__ import annotations

import argparse
import json
import threading
from collections.abc import Iterator
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any

import httpx
import pytest

from cerebra.cli.gateway_client import fetch_alerts, format_status

STATUS: dict[str, Any] = {
    "robot": "default", "instruction": "go to the white cylinder", "instruction_id": "i1", "source": "fallback",
    "last_twist": {"linear_x": 0.1, "angular_z": 0.0}, "brain_latency_ms": None, "brain_action_age_s": None,
    "brain_requests": 180, "brain_failures": 177, "brain_model": "", "last_brain_error": "HTTP 502",
    "lidar": {"front_min_m": 1.0, "left_min_m": 1.0, "right_min_m": 1.0, "obstacle_front": False},
    "loop": {"control_hz": 10.0, "last_compute_ms": 0.4, "overruns": 0, "ticks": 900},
    "sim_connected": True, "sim_time": 90.0, "observation_age_s": 0.05, "episode_id": "e1",
    "brain_outcomes": {"ok": 3, "http_502": 177},
}
ALERT = {"name": "BrainFailing", "severity": "critical", "summary": "most brain requests fail",
         "since": "2026-12-15T13:00:00Z"}


def test_status_shows_brain_outcomes_and_alerts_on_top() -> None:
    text = format_status(STATUS, [ALERT])
    lines = text.splitlines()
    assert lines[0].startswith("ALERT        CRITICAL BrainFailing: most brain requests fail")
    assert "since 2026-12-15T13:00:00Z" in lines[0]
    assert "brain asks   ok 3, http_502 177" in text


def test_status_without_outcomes_or_alerts_shows_neither() -> None:
    text = format_status({k: v for k, v in STATUS.items() if k != "brain_outcomes"}, None)
    assert "ALERT" not in text and "brain asks" not in text


def test_status_escapes_terminal_controls_in_alerts_model_and_instruction() -> None:
    """An alert that would retitle the terminal and clear the screen is printed as visible escapes."""
    evil = {"name": "Retitle\x1b]0;pwned\x07", "severity": "crit\x1b[2J", "summary": "clear\x1b[H\x1b[2J\u202e",
            "since": "\x9b31m"}
    text = format_status({**STATUS, "brain_model": "m\x1b[31mred", "instruction": "go\u2066 left",
                          "last_brain_error": "bad\rline", "brain_outcomes": {"ok\x1b": 1}}, [evil])
    assert not any(c in text for c in "\x1b\x07\x9b\r\u202e\u2066"), repr(text)
    assert "\\x1b]0;pwned\\x07" in text and "m\\x1b[31mred" in text and "go\\u2066 left" in text
    assert len(text.splitlines()) == len(format_status(STATUS, [ALERT]).splitlines())


class _Gateway(BaseHTTPRequestHandler):
    alerts: list[dict[str, Any]] | None = None

    def do_GET(self) -> None:
        if self.path != "/alerts" or self.alerts is None:
            self.send_response(404)
            body = b'{"detail":"Not Found"}'
        else:
            self.send_response(200)
            body = json.dumps({"alerts": self.alerts}).encode()
        self.send_header("content-type", "application/json")
        self.send_header("content-length", str(len(body)))
        self.end_headers()
        self.wfile.write(body)

    def log_message(self, *_args: object) -> None:
        return None


@pytest.fixture()
def gateway() -> Iterator[tuple[str, type[_Gateway]]]:
    handler = type("Gateway", (_Gateway,), {"alerts": None})
    server = ThreadingHTTPServer(("127.0.0.1", 0), handler)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    try:
        yield f"http://127.0.0.1:{server.server_address[1]}", handler
    finally:
        server.shutdown()
        server.server_close()


def test_fetch_alerts_follows_the_route_or_its_absence(gateway: tuple[str, type[_Gateway]]) -> None:
    url, handler = gateway
    args = argparse.Namespace(url=url, token="")
    with httpx.Client(timeout=5) as client:
        assert fetch_alerts(client, args) is None  # 404: an older gateway, nothing shown
        handler.alerts = [ALERT]
        assert fetch_alerts(client, args) == [ALERT]
        handler.alerts = []
        assert fetch_alerts(client, args) == []
