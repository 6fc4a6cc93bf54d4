"""A client that disconnects mid-body is counted as a client disconnect (status 499), with no traceback
and no 500."""

from __future__ import annotations

import socket
import tempfile
import time
from collections.abc import Callable
from urllib.parse import urlparse

import httpx
from gateway_testutil import Gateway, Robot


def cut_off(url: str, path: str, declared: int = 1000, sent: bytes = b'{"text": "go to') -> None:
    u = urlparse(url)
    with socket.create_connection((u.hostname, u.port), timeout=5) as s:
        s.sendall(f"POST {path} HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\n"
                  f"Content-Length: {declared}\r\n\r\n".encode() + sent)
        time.sleep(0.2)


def count(metrics: str, status: str, route: str) -> float:
    total = 0.0
    for line in metrics.splitlines():
        if line.startswith("cerebra_gateway_requests_total") and f'code="{status}"' in line and route in line:
            total += float(line.rsplit(" ", 1)[1])
    return total


def test_a_client_gone_mid_body_is_a_499_without_a_traceback(robot: Robot,
                                                             start_gateway: Callable[..., Gateway]) -> None:
    with tempfile.TemporaryFile(mode="w+") as log:
        g = start_gateway(log, cerebellum_addr=robot.cerebellum_addr, sim_addr=robot.sim_addr, rate_limit_per_min=0)
        try:
            for _ in range(3):
                cut_off(g.url, "/instruction")
            time.sleep(0.5)
            m = httpx.get(f"{g.url}/metrics", timeout=10).text
            assert count(m, "499", "/instruction") == 3, m
            assert count(m, "500", "/instruction") == 0
            assert httpx.get(f"{g.url}/health", timeout=10).status_code == 200   # still serving
        finally:
            g.proc.stop()
        log.seek(0)
        text = log.read()
    assert "Traceback" not in text and "ClientDisconnect" not in text, text[-3000:]
