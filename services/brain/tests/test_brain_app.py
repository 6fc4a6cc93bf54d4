"""The HTTP layer over a backend whose upstream comes and goes, served by real uvicorn over loopback.

The stand-in backend does what the upstream backends document (cerebra.brain.policy): when its
upstream is down, infer() raises a BrainError carrying `retry_after_s` and health() says
`ready: False`; health() may add `response_format`.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from typing import Any

import httpx
import pytest
import uvicorn
from brain_testutil import jpeg_b64, scene

from cerebra.brain.app import BrainRuntime, create_app
from cerebra.brain.pacing import RefusalPacer
from cerebra.brain.policy import BrainError, Inference, Observation
from cerebra.brain.settings import BrainSettings
from cerebra.common.net import free_port
from cerebra.common.polling import wait_until


class UpstreamDownError(BrainError):
    status = 503

    def __init__(self, detail: str, retry_after_s: float) -> None:
        super().__init__(detail)
        self.retry_after_s = retry_after_s


class FlakyUpstreamPolicy:
    backend = "flaky"
    model = "flaky:1"
    device = "cpu"
    decode_width = 1
    concurrent = False
    stateless = False

    def __init__(self) -> None:
        self.up = True
        self.probes = 0

    def load(self) -> None:
        pass

    def reset(self) -> None:
        pass

    def health(self) -> dict[str, Any]:
        self.probes += 1
        return {"ready": self.up, "upstream": "http://upstream.invalid", "response_format": "json_schema"}

    def infer(self, obs: Observation) -> Inference:
        raise UpstreamDownError("upstream unavailable", retry_after_s=2.2)


@pytest.fixture
def served() -> Iterator[tuple[httpx.Client, FlakyUpstreamPolicy]]:
    policy = FlakyUpstreamPolicy()
    rt = BrainRuntime(BrainSettings(), policy)
    rt.load()
    port = free_port()
    server = uvicorn.Server(uvicorn.Config(create_app(rt), host="127.0.0.1", port=port, lifespan="off",
                                           log_level="warning"))
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    wait_until(lambda: server.started, 30, "uvicorn to start")
    with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=30) as client:
        yield client, policy
    server.should_exit = True
    thread.join(10)


def test_retry_after_from_the_backend_error_in_whole_seconds(served):
    client, _ = served
    r = client.post("/act", json={"instruction": "go", "image_b64": jpeg_b64(scene())})
    assert r.status_code == 503 and r.json()["detail"] == "upstream unavailable"
    assert r.headers["retry-after"] == "3"


def test_health_and_readiness_metric_follow_the_backend(served):
    client, policy = served
    h = client.get("/health")
    assert h.status_code == 200 and h.json()["ready"] is True
    assert h.json()["response_format"] == "json_schema"
    policy.up = False
    wait_until(lambda: client.get("/health").status_code == 503, 30, "/health to say not ready")
    assert client.get("/health").json()["ready"] is False
    assert 'cerebra_brain_ready{backend="flaky"} 0.0' in client.get("/metrics").text
    policy.up = True
    wait_until(lambda: client.get("/health").status_code == 200, 30, "/health to say ready again")
    assert 'cerebra_brain_ready{backend="flaky"} 1.0' in client.get("/metrics").text


def test_health_probes_the_backend_at_most_once_a_second(served):
    client, policy = served
    before, t0 = policy.probes, time.monotonic()
    for _ in range(50):
        assert client.get("/health").status_code == 200
        client.get("/metrics")
    elapsed = time.monotonic() - t0
    assert policy.probes - before <= elapsed + 1   # 100 checks, one probe per started second


def test_refusals_beyond_the_burst_are_paced_not_dropped():
    pacer = RefusalPacer(rate=100, burst=3, max_wait_s=1.0)
    waits = [pacer.delay(10.0) for _ in range(6)]
    assert waits[:3] == [0.0, 0.0, 0.0]
    assert waits[3:] == pytest.approx([0.01, 0.02, 0.03])
    assert pacer.delay(20.0) == 0.0            # an idle spell refills the burst
    assert all(w <= 1.0 for w in (pacer.delay(20.0) for _ in range(500)))
    assert RefusalPacer(rate=0).delay(1.0) == 0.0
