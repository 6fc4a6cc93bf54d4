"""ollama and cloud backends against small local HTTP servers that speak the real wire formats.

The stand-ins (tests/standins) record every request so the tests can assert what the brain really
sent (model, prompt with the scan summary, image, schema, auth), and can answer with garbage,
malformed JSON, HTTP 500 or nothing at all (timeout).
"""

from __future__ import annotations

import base64
from collections.abc import Iterator

import pytest
from brain_testutil import Brain, jpeg_b64, scene, start_brain, stop_brain
from standins.brainproc import brain_log
from standins.ollama import OllamaStandIn
from standins.openai import TRACEBACK, VALID, OpenAIStandIn
from standins.server import Answer, StandInServer

SCAN = {"source": "laser_scan", "scan": {"ok": True, "front_min_m": 0.93, "left_min_m": 1.25,
                                          "right_min_m": 0.61, "global_min_m": 0.61, "obstacle_front": False}}
KEY = "sk-test-very-secret-key-123"
GARBAGE = "I think you should drive forward a bit."


@pytest.fixture(scope="module")
def ollama() -> Iterator[tuple[OllamaStandIn, Brain]]:
    srv = OllamaStandIn(capabilities=["completion", "vision"])
    brain = start_brain("--backend", "ollama", "--ollama-url", srv.url, "--ollama-model", "qwen2.5vl:3b",
                        "--ollama-timeout-s", "1")
    yield srv, brain
    stop_brain(brain)
    srv.close()


@pytest.fixture(scope="module")
def cloud() -> Iterator[tuple[OpenAIStandIn, Brain]]:
    srv = OpenAIStandIn("openai")
    brain = start_brain("--backend", "cloud", "--cloud-base-url", srv.url + "/v1", "--cloud-model", "gpt-test",
                        "--cloud-timeout-s", "1", env={"CLOUD_API_KEY": KEY})
    yield srv, brain
    stop_brain(brain)
    srv.close()


@pytest.fixture(params=["ollama", "cloud"])
def upstream(request, ollama, cloud) -> Iterator[tuple[StandInServer, Brain]]:
    srv, brain = ollama if request.param == "ollama" else cloud
    srv.override = None
    srv.requests.clear()
    yield srv, brain
    srv.override = None
    srv.reply = lambda _: VALID


def _error_answer(srv: StandInServer, status: int, message: str) -> Answer:
    return Answer(status, {"error": message} if isinstance(srv, OllamaStandIn) else {"error": {"message": message}})


def test_ollama_request_fields(ollama):
    srv, brain = ollama
    image = jpeg_b64(scene())
    r = brain.client.post("/act", json={"instruction": "go to the white cylinder", "image_b64": image,
                                        "sensor_context": SCAN})
    assert r.status_code == 200, r.text
    assert r.json()["action"] == {"linear_x": 0.2, "angular_z": -0.3}
    assert r.json()["model"] == "ollama:qwen2.5vl:3b"
    seen = srv.posts("/api/chat")[-1]
    body = seen.body
    assert body["model"] == "qwen2.5vl:3b" and body["stream"] is False
    assert body["format"]["required"] == ["linear_x", "angular_z", "done"]
    user = body["messages"][-1]
    assert user["role"] == "user" and user["images"] == [image]
    assert "go to the white cylinder" in user["content"]
    assert "front_min_m=0.93" in user["content"] and "right_min_m=0.61" in user["content"]
    assert "JSON" in body["messages"][0]["content"]
    health = brain.client.get("/health").json()
    assert health["response_format"] == "schema" and health["image_check"] == "passed"


def test_cloud_request_fields(cloud):
    srv, brain = cloud
    image = jpeg_b64(scene())
    r = brain.client.post("/act", json={"instruction": "go to the white cylinder", "image_b64": image,
                                        "sensor_context": SCAN})
    assert r.status_code == 200, r.text
    assert r.json()["model"] == "cloud:gpt-test"
    seen = srv.posts("/chat/completions")[-1]
    body = seen.body
    assert seen.headers["Authorization"] == f"Bearer {KEY}"
    assert body["model"] == "gpt-test" and body["max_tokens"] == 1024 and body["temperature"] == 0.2
    parts = body["messages"][-1]["content"]
    text = next(p["text"] for p in parts if p["type"] == "text")
    url = next(p["image_url"]["url"] for p in parts if p["type"] == "image_url")
    assert url == "data:image/jpeg;base64," + image
    assert "front_min_m=0.93" in text
    rf = body["response_format"]
    assert rf["type"] == "json_schema" and rf["json_schema"]["schema"]["required"] == ["linear_x", "angular_z", "done"]
    assert brain.client.get("/health").json()["response_format"] == "json_schema"


def test_no_sensor_context_means_no_scan_in_prompt(ollama):
    srv, brain = ollama
    assert brain.act().status_code == 200
    assert "Lidar" not in srv.posts("/api/chat")[-1].body["messages"][-1]["content"]


def test_answer_is_clamped_to_the_brain_range(upstream):
    srv, brain = upstream
    srv.reply = lambda _: 'Sure! {"linear_x": 9.0, "angular_z": -7} and more text {"x": 1}'
    assert brain.act().json()["action"] == {"linear_x": 5.5, "angular_z": -2.5}


def test_garbage_text_is_502_logged_not_echoed(upstream):
    srv, brain = upstream
    srv.reply = lambda _: GARBAGE
    r = brain.act()
    assert r.status_code == 502
    assert GARBAGE not in r.text
    assert GARBAGE in brain_log(brain)
    assert "cerebra_brain_parse_failures_total" in brain.client.get("/metrics").text
    srv.reply = lambda _: VALID
    assert brain.act().status_code == 200


def test_upstream_500_is_502_without_its_body(upstream):
    srv, brain = upstream
    srv.override = _error_answer(srv, 500, TRACEBACK)
    r = brain.act()
    assert r.status_code == 502 and "HTTP 500" in r.json()["detail"]
    assert "Traceback" not in r.text and "site-packages" not in r.text
    assert "site-packages" in brain_log(brain)


def test_malformed_json_is_502(upstream):
    srv, brain = upstream
    srv.override = Answer(200, b'{"choices": [ {"message": ')
    r = brain.act()
    assert r.status_code == 502 and '{"choices"' not in r.text


def test_timeout_is_504(upstream):
    srv, brain = upstream
    srv.frozen = True
    try:
        r = brain.act()
    finally:
        srv.frozen = False
    assert r.status_code == 504 and "1s" in r.json()["detail"]
    assert brain.act().status_code == 200


def test_rate_limit_is_503(upstream):
    srv, brain = upstream
    srv.override = _error_answer(srv, 429, "slow down")
    r = brain.act()
    assert r.status_code == 503 and "429" in r.json()["detail"] and "slow down" not in r.text


def test_bad_image_never_reaches_the_upstream(upstream):
    srv, brain = upstream
    n = len(srv.posts())
    r = brain.client.post("/act", json={"instruction": "go", "image_b64": base64.b64encode(b"GIF89a....").decode()})
    assert r.status_code == 200 and "JPEG" in r.json()["image_error"] and len(srv.posts()) == n


def test_cloud_key_is_never_echoed(cloud):
    srv, brain = cloud
    srv.override = Answer(401, {"error": {"message": f"Incorrect API key provided: {KEY}"}})
    try:
        r = brain.act()
    finally:
        srv.override = None
    assert r.status_code == 502 and "401" in r.json()["detail"]
    assert KEY not in r.text
    assert KEY not in brain.client.get("/health").text
    assert KEY not in brain.client.get("/metrics").text
    assert KEY not in brain_log(brain)


def test_the_models_done_becomes_the_answers_typed_done(upstream):
    """The task contract over HTTP, for every upstream: `"done": true` in the model's text -> `done` {reason}."""
    srv, brain = upstream
    srv.reply = lambda _: '{"linear_x": 0, "angular_z": 0, "done": true}'
    body = brain.act().json()
    assert body["action"] == {"linear_x": 0.0, "angular_z": 0.0} and body["done"] == {"reason": "the model said done"}
    srv.reply = lambda _: '{"linear_x": 0.1, "angular_z": 0, "done": false}'
    assert "done" not in brain.act().json()
