"""ollama and cloud backends against small local HTTP servers that speak the real wire formats.

The stand-ins record every request so the tests can assert what the brain really sent
(model, prompt with the scan summary, image, schema, auth), and can answer with
garbage, malformed JSON, HTTP 500 or nothing at all (timeout).
"""

from __future__ import annotations

import base64
import json
import threading
import time
from collections.abc import Iterator
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import pytest
from brain_testutil import jpeg_b64, scene

SCAN = {"source": "laser_scan", "scan": {"ok": True, "front_min_m": 0.93, "left_min_m": 1.25,
                                          "right_min_m": 0.61, "global_min_m": 0.61, "obstacle_front": False}}
KEY = "sk-test-very-secret-key-123"


class StandIn:
    """One fake model server; `mode` picks the next answers."""

    def __init__(self, kind: str) -> None:
        self.kind = kind
        self.mode = "ok"
        self.reply_text = '{"linear_x": 0.2, "angular_z": -0.3}'
        self.requests: list[tuple[str, dict, dict]] = []
        outer = self

        class Handler(BaseHTTPRequestHandler):
            def do_POST(self) -> None:
                body = json.loads(self.rfile.read(int(self.headers["Content-Length"])))
                outer.requests.append((self.path, dict(self.headers), body))
                code, payload = outer.answer(self.path, body)
                if code == 0:
                    time.sleep(3)
                    code = 200
                data = payload if isinstance(payload, bytes) else json.dumps(payload).encode()
                try:
                    self.send_response(code)
                    self.send_header("Content-Type", "application/json")
                    self.send_header("Content-Length", str(len(data)))
                    self.end_headers()
                    self.wfile.write(data)
                except (BrokenPipeError, ConnectionResetError):
                    pass

            def log_message(self, *args: object) -> None:
                pass

        self.server = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.server.daemon_threads = True
        self.url = f"http://127.0.0.1:{self.server.server_address[1]}"
        threading.Thread(target=self.server.serve_forever, daemon=True).start()

    def answer(self, path: str, body: dict) -> tuple[int, object]:
        if self.mode == "500":
            return 500, {"error": {"message": "model crashed"}}
        if self.mode == "slow":
            return 0, {}
        if self.mode == "malformed":
            return 200, b'{"choices": [ {"message": '
        if self.mode == "no_schema" and "response_format" in body:
            return 400, {"error": {"message": "response_format json_schema is not supported by this server"}}
        if self.mode == "auth":
            return 401, {"error": {"message": f"Incorrect API key provided: {KEY}"}}
        text = self.reply_text if self.mode in ("ok", "no_schema") else "I think you should drive forward a bit."
        if self.kind == "ollama":
            return 200, {"model": body["model"], "created_at": "2026-01-01T00:00:00Z",
                         "message": {"role": "assistant", "content": text}, "done": True, "done_reason": "stop"}
        return 200, {"id": "chatcmpl-1", "object": "chat.completion", "created": 0, "model": body["model"],
                     "choices": [{"index": 0, "finish_reason": "stop",
                                  "message": {"role": "assistant", "content": text}}],
                     "usage": {"prompt_tokens": 1, "completion_tokens": 1, "total_tokens": 2}}

    def close(self) -> None:
        self.server.shutdown()
        self.server.server_close()


@pytest.fixture(scope="module")
def ollama() -> Iterator[tuple[StandIn, object]]:
    from brain_testutil import start_brain, stop_brain

    srv = StandIn("ollama")
    brain = start_brain("--backend", "ollama", "--ollama-url", srv.url, "--ollama-model", "qwen2.5vl:3b",
                        "--ollama-timeout-s", "1")
    yield srv, brain
    stop_brain(brain)
    srv.close()


@pytest.fixture(scope="module")
def cloud() -> Iterator[tuple[StandIn, object]]:
    from brain_testutil import start_brain, stop_brain

    srv = StandIn("cloud")
    brain = start_brain("--backend", "cloud", "--cloud-base-url", srv.url + "/v1", "--cloud-model", "gpt-test",
                        "--cloud-timeout-s", "1", env={"CLOUD_API_KEY": KEY})
    yield srv, brain
    stop_brain(brain)
    srv.close()


@pytest.fixture(params=["ollama", "cloud"])
def upstream(request, ollama, cloud):
    srv, brain = ollama if request.param == "ollama" else cloud
    srv.mode = "ok"
    srv.requests.clear()
    yield srv, brain
    srv.mode = "ok"


def test_ollama_request_fields(ollama):
    srv, brain = ollama
    srv.mode, srv.requests[:] = "ok", []
    image = jpeg_b64(scene())
    r = brain.client.post("/act", json={"instruction": "go to the white cylinder", "image_b64": image,
                                        "sensor_context": SCAN})
    assert r.status_code == 200, r.text
    assert r.json()["action"] == {"linear_x": 0.2, "angular_z": -0.3}
    assert r.json()["model"] == "ollama:qwen2.5vl:3b"
    path, _, body = srv.requests[-1]
    assert path == "/api/chat"
    assert body["model"] == "qwen2.5vl:3b" and body["stream"] is False
    assert body["format"]["required"] == ["linear_x", "angular_z"]
    user = body["messages"][-1]
    assert user["role"] == "user" and user["images"] == [image]
    assert "go to the white cylinder" in user["content"]
    assert "front_min_m=0.93" in user["content"] and "right_min_m=0.61" in user["content"]
    assert "JSON" in body["messages"][0]["content"]


def test_cloud_request_fields(cloud):
    srv, brain = cloud
    srv.mode, srv.requests[:] = "ok", []
    image = jpeg_b64(scene())
    r = brain.client.post("/act", json={"instruction": "go to the white cylinder", "image_b64": image,
                                        "sensor_context": SCAN})
    assert r.status_code == 200, r.text
    assert r.json()["model"] == "cloud:gpt-test"
    path, headers, body = srv.requests[-1]
    assert path == "/v1/chat/completions"
    assert headers["Authorization"] == f"Bearer {KEY}"
    assert body["model"] == "gpt-test" and body["max_tokens"] == 1024 and body["temperature"] == 0.2
    parts = body["messages"][-1]["content"]
    text = next(p["text"] for p in parts if p["type"] == "text")
    url = next(p["image_url"]["url"] for p in parts if p["type"] == "image_url")
    assert url == "data:image/jpeg;base64," + image
    assert "front_min_m=0.93" in text
    rf = body["response_format"]
    assert rf["type"] == "json_schema" and rf["json_schema"]["schema"]["required"] == ["linear_x", "angular_z"]


def test_no_sensor_context_means_no_scan_in_prompt(ollama):
    srv, brain = ollama
    srv.mode = "ok"
    assert brain.act().status_code == 200
    assert "Lidar" not in srv.requests[-1][2]["messages"][-1]["content"]


def test_answer_is_clamped_to_the_brain_range(upstream):
    srv, brain = upstream
    srv.reply_text = 'Sure! {"linear_x": 9.0, "angular_z": -7} and more text {"x": 1}'
    try:
        a = brain.act().json()["action"]
    finally:
        srv.reply_text = '{"linear_x": 0.2, "angular_z": -0.3}'
    assert a == {"linear_x": 5.5, "angular_z": -2.5}


def test_garbage_text_is_502_with_the_raw_text(upstream):
    srv, brain = upstream
    srv.mode = "garbage"
    r = brain.act()
    assert r.status_code == 502
    assert "drive forward a bit" in r.json()["detail"]
    assert "cerebra_brain_parse_failures_total" in brain.client.get("/metrics").text
    srv.mode = "ok"
    assert brain.act().status_code == 200


def test_upstream_500_is_502(upstream):
    srv, brain = upstream
    srv.mode = "500"
    r = brain.act()
    assert r.status_code == 502 and "500" in r.json()["detail"] and "model crashed" in r.json()["detail"]


def test_malformed_json_is_502(upstream):
    srv, brain = upstream
    srv.mode = "malformed"
    assert brain.act().status_code == 502


def test_timeout_is_504(upstream):
    srv, brain = upstream
    srv.mode = "slow"
    r = brain.act()
    assert r.status_code == 504 and "1s" in r.json()["detail"]
    srv.mode = "ok"
    assert brain.act().status_code == 200


def test_bad_image_never_reaches_the_upstream(upstream):
    srv, brain = upstream
    n = len(srv.requests)
    r = brain.client.post("/act", json={"instruction": "go", "image_b64": base64.b64encode(b"GIF89a....").decode()})
    assert r.status_code == 400 and len(srv.requests) == n


def test_cloud_falls_back_to_text_when_response_format_is_refused(brain_factory):
    srv = StandIn("cloud")
    srv.mode = "no_schema"
    try:
        brain = brain_factory("--backend", "cloud", "--cloud-base-url", srv.url + "/v1", "--cloud-model", "m")
        assert brain.act().status_code == 200
        assert brain.act().status_code == 200
        with_schema = ["response_format" in body for _, _, body in srv.requests]
        assert with_schema == [True, False, False]  # asked once, then plain text + parser
        assert "Authorization" not in srv.requests[-1][1]
        assert brain.client.get("/health").json()["response_format"] == "text"
    finally:
        srv.close()


def test_cloud_key_is_never_echoed(cloud):
    srv, brain = cloud
    srv.mode = "auth"
    try:
        r = brain.act()
    finally:
        srv.mode = "ok"
    assert r.status_code == 502 and "401" in r.json()["detail"]
    assert KEY not in r.text
    assert KEY not in brain.client.get("/health").text
    assert KEY not in brain.client.get("/metrics").text


def test_unreachable_upstream_is_502(brain_factory):
    import socket

    with socket.socket() as s:  # a port that was free a moment ago: nothing listens there
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    brain = brain_factory("--backend", "ollama", "--ollama-url", f"http://127.0.0.1:{port}")
    r = brain.act()
    assert r.status_code == 502 and "cannot reach" in r.json()["detail"]
