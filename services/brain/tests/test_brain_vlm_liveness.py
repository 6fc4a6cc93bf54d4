"""Honest upstream state: an upstream that is down, goes away, hangs or comes back.

The brain probes its upstream in the background (GET /v1/models, GET /api/tags, never a
generation): /health turns not ready when it goes away and ready when it is back, and /act fails
fast with 503 + Retry-After while it is known to be down (504 only for a generation that times out).
"""

from __future__ import annotations

import pytest
from brain_testutil import Brain, stop_brain
from standins.brainproc import health_shows, start_listening
from standins.ollama import OllamaStandIn
from standins.openai import OpenAIStandIn
from standins.server import StandInServer

from cerebra.common.net import free_port

FAST_PROBE = {"CLOUD_PROBE_TIMEOUT_S": "0.5", "OLLAMA_PROBE_TIMEOUT_S": "0.5"}


def _brain(kind: str, port: int, *extra: str) -> Brain:
    url = f"http://127.0.0.1:{port}"
    if kind == "cloud":
        return start_listening("--backend", "cloud", "--cloud-base-url", url + "/v1", "--cloud-model", "tiny-vlm",
                               "--cloud-timeout-s", "1", *extra, env=FAST_PROBE)
    return start_listening("--backend", "ollama", "--ollama-url", url, "--ollama-model", "qwen2.5vl:3b",
                           "--ollama-timeout-s", "1", *extra, env=FAST_PROBE)


def _standin(kind: str, port: int, start: bool = True) -> StandInServer:
    if kind == "cloud":
        return OpenAIStandIn("openai", port=port, start=start)
    return OllamaStandIn(capabilities=["completion", "vision"], port=port, start=start)


def _is_unavailable(brain: Brain) -> None:
    r = brain.act()
    assert r.status_code == 503, r.text
    assert "unreachable" in r.json()["detail"] or "cannot reach" in r.json()["detail"]
    assert int(r.headers["Retry-After"]) >= 1


@pytest.mark.parametrize("kind", ["cloud", "ollama"])
def test_down_at_start_then_up(kind):
    port = free_port()
    brain = _brain(kind, port)
    srv = _standin(kind, port, start=False)
    try:
        health = brain.client.get("/health")
        assert health.status_code == 503 and health.json()["upstream_up"] is False
        _is_unavailable(brain)
        srv.start()
        health_shows(brain, "ready", True, timeout_s=10)
        assert brain.act().status_code == 200
        chats = [p for p in srv.posts() if p.path.endswith(("/chat/completions", "/api/chat"))]
        assert len(chats) >= 2   # the deferred start-up checks ran, then the /act
    finally:
        stop_brain(brain)
        srv.close()


@pytest.mark.parametrize("kind", ["cloud", "ollama"])
def test_goes_away_and_comes_back(kind):
    port = free_port()
    srv = _standin(kind, port)
    brain = _brain(kind, port)
    try:
        health_shows(brain, "ready", True)
        assert brain.act().status_code == 200
        srv.stop()
        _is_unavailable(brain)             # connection refused: 503 at once
        health_shows(brain, "ready", False, timeout_s=10)
        assert brain.client.get("/health").status_code == 503
        _is_unavailable(brain)             # now without even trying: the prober knows
        srv.start()
        health_shows(brain, "ready", True, timeout_s=10)
        assert brain.act().status_code == 200
    finally:
        stop_brain(brain)
        srv.close()


def test_a_hung_upstream_turns_not_ready_and_act_fails_fast():
    port = free_port()
    srv = _standin("cloud", port)
    brain = _brain("cloud", port)
    try:
        health_shows(brain, "ready", True)
        srv.hung = True                    # accepts connections, never answers
        health_shows(brain, "upstream_up", False, timeout_s=10)
        _is_unavailable(brain)
        srv.hung = False
        health_shows(brain, "ready", True, timeout_s=10)
        assert brain.act().status_code == 200
    finally:
        srv.hung = False
        stop_brain(brain)
        srv.close()


def test_a_generation_that_hangs_is_504_and_the_upstream_stays_ready():
    port = free_port()
    srv = _standin("cloud", port)
    brain = _brain("cloud", port)
    try:
        health_shows(brain, "ready", True)
        srv.frozen = True                  # generations hang, /v1/models answers
        r = brain.act()
        assert r.status_code == 504 and "no answer within 1s" in r.json()["detail"]
        assert brain.client.get("/health").json()["ready"] is True
    finally:
        srv.frozen = False
        stop_brain(brain)
        srv.close()


def test_a_one_request_at_a_time_server_busy_with_our_generation_stays_ready():
    """llama-cpp-python answers GET /v1/models only after the running generation: a probe that times
    out while our own request is in flight means busy, not gone (before: 503 for the next /act)."""
    port = free_port()
    srv = _standin("cloud", port)
    brain = _brain("cloud", port, "--cloud-timeout-s", "10")
    try:
        health_shows(brain, "ready", True)
        srv.serial, srv.post_delay_s = True, 1.5   # > the 0.5 s probe timeout, every second
        assert [brain.act().status_code for _ in range(3)] == [200, 200, 200]
        assert brain.client.get("/health").json()["ready"] is True
    finally:
        stop_brain(brain)
        srv.close()
