"""A client that disconnects mid-body is counted as a client disconnect (status 499), not as a 422, and
leaves no traceback."""

from __future__ import annotations

import socket
import time
from urllib.parse import urlparse


def cut_off(url: str) -> None:
    u = urlparse(url)
    with socket.create_connection((u.hostname, u.port), timeout=5) as s:
        s.sendall(b"POST /act HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\nContent-Length: 5000\r\n\r\n"
                  b'{"instruction": "go", "image_b64": "/9j/')
        time.sleep(0.2)


def status_count(metrics: str, status: str) -> float:
    return sum(float(line.rsplit(" ", 1)[1]) for line in metrics.splitlines()
               if line.startswith("cerebra_brain_requests_total{") and f'status="{status}"' in line)


def test_a_client_gone_mid_body_is_a_499_not_a_422(brain_factory) -> None:
    brain = brain_factory("--backend", "rule", "--workers", "1")
    for _ in range(3):
        cut_off(brain.url)
    time.sleep(0.5)
    m = brain.client.get("/metrics").text
    assert status_count(m, "499") == 3, m[-3000:]
    assert status_count(m, "422") == 0
    assert brain.act().status_code == 200   # still serving
    assert "Traceback" not in brain.stderr()
