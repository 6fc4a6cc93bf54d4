"""/act input validation, limits, health and metrics over real HTTP; the service keeps serving after errors."""

from __future__ import annotations

import base64
import concurrent.futures
import re
import socket
import time

import cv2
import httpx
import numpy as np
from brain_testutil import jpeg_b64, scene

from cerebra.common.polling import wait_until


def good_body() -> dict:
    return {"instruction": "go to the white cylinder", "image_b64": jpeg_b64(scene())}


def assert_still_serving(brain) -> None:
    assert brain.client.post("/act", json=good_body()).status_code == 200


def test_invalid_base64_is_422_naming_the_image(rule_brain):
    """The schema's base64 pattern is what the server enforces."""
    for junk in ["not base64 %%%", "QUJD"[:3], "data:image/jpeg;base64,%%%%"]:
        r = rule_brain.client.post("/act", json={"instruction": "go", "image_b64": junk})
        assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["body", "image_b64"], junk
    assert_still_serving(rule_brain)


def assert_unusable_image(r, says: str) -> None:
    """Schema-valid base64 whose pixels cannot be used: 200, the zero action (no decision), image_error says why."""
    assert r.status_code == 200, r.text
    body = r.json()
    assert says in body["image_error"], body
    assert body["action"] == {"linear_x": 0.0, "angular_z": 0.0} and "actions" not in body
    assert body["raw"].startswith("image unusable")


def test_non_image_bytes_get_the_zero_action_and_image_error(rule_brain):
    junk = base64.b64encode(b"hello, this is not a picture at all").decode()
    assert_unusable_image(rule_brain.client.post("/act", json={"instruction": "go", "image_b64": junk}), "JPEG")
    # The shortest schema-valid base64 schemathesis sends ("00==" is one byte, 0xd3).
    assert_unusable_image(rule_brain.client.post("/act", json={"instruction": "go", "image_b64": "00=="}), "JPEG")
    assert_still_serving(rule_brain)


def test_truncated_jpeg_gets_the_zero_action_and_image_error(rule_brain):
    raw = base64.b64decode(jpeg_b64(scene()))
    r = rule_brain.client.post("/act", json={"instruction": "go", "image_b64": base64.b64encode(raw[:40]).decode()})
    assert_unusable_image(r, "image")
    assert_still_serving(rule_brain)


def test_empty_and_whitespace_instruction_or_image_is_422_naming_the_field(rule_brain):
    """The schema says what is refused (minLength, a non-blank pattern): an empty field is a schema error."""
    for field, text in [("instruction", ""), ("instruction", "   \n\t"), ("image_b64", "")]:
        r = rule_brain.client.post("/act", json={**good_body(), field: text})
        assert r.status_code == 422, (field, text)
        assert r.json()["detail"][0]["loc"] == ["body", field]


def test_missing_fields_and_wrong_types_are_422(rule_brain):
    cases = [{"instruction": "go"}, {"image_b64": jpeg_b64(scene())},
             {**good_body(), "instruction": 12}, {**good_body(), "timestamp": "yesterday"},
             {**good_body(), "sensor_context": [1, 2]}]
    for body in cases:
        r = rule_brain.client.post("/act", json=body)
        assert r.status_code == 422, body
        assert isinstance(r.json()["detail"], list) and r.json()["detail"][0]["loc"][0] == "body"
    r = rule_brain.client.post("/act", content=b"{not json", headers={"content-type": "application/json"})
    assert r.status_code == 422
    assert_still_serving(rule_brain)


def test_optional_fields_are_accepted(rule_brain):
    body = {**good_body(), "timestamp": time.time(),
            "sensor_context": {"source": "laser_scan", "scan": {"ok": False, "reason": "no finite range"}}}
    assert rule_brain.client.post("/act", json=body).status_code == 200


def test_oversized_body_is_413(brain_factory):
    brain = brain_factory("--backend", "rule", "--max-body-bytes", "20000")
    big = {"instruction": "go", "image_b64": "A" * 30000}
    r = brain.client.post("/act", json=big)
    assert r.status_code == 413 and "limit" in r.json()["detail"]
    # Chunked upload without Content-Length is cut off while streaming.
    def chunks():
        yield b'{"instruction": "go", "image_b64": "'
        for _ in range(10):
            yield b"A" * 4000
        yield b'"}'
    r = brain.client.post("/act", content=chunks(), headers={"content-type": "application/json"})
    assert r.status_code == 413
    assert_still_serving(brain)


def test_too_many_pixels_are_judged_from_the_header(brain_factory):
    brain = brain_factory("--backend", "rule", "--max-pixels", "100000")
    img = np.full((400, 400, 3), 128, np.uint8)  # 160k pixels, tiny JPEG
    r = brain.client.post("/act", json={"instruction": "go", "image_b64": jpeg_b64(img)})
    assert_unusable_image(r, "400x400")
    ok, png = cv2.imencode(".png", img)
    r = brain.client.post("/act", json={"instruction": "go", "image_b64": base64.b64encode(png.tobytes()).decode()})
    assert_unusable_image(r, "pixels")
    assert_still_serving(brain)


def test_png_is_accepted(rule_brain):
    ok, png = cv2.imencode(".png", scene(cx=60))
    r = rule_brain.client.post("/act", json={"instruction": "go to the cylinder",
                                             "image_b64": base64.b64encode(png.tobytes()).decode()})
    assert r.status_code == 200 and r.json()["action"]["angular_z"] > 0


def test_health_reports_backend_and_readiness(rule_brain):
    h = rule_brain.client.get("/health").json()
    assert h["ok"] is True and h["ready"] is True and h["backend"] == "rule" and h["device"] == "cpu"
    assert h["model"]


def test_metrics_count_requests_by_status(rule_brain):
    junk = base64.b64encode(b"not an image").decode()
    rule_brain.client.post("/act", json={"instruction": "go", "image_b64": junk})
    assert_still_serving(rule_brain)
    text = rule_brain.client.get("/metrics").text
    assert 'cerebra_brain_requests_total{backend="rule",status="200"}' in text
    assert 'cerebra_brain_requests_total{backend="rule",status="400"}' in text
    assert 'cerebra_brain_request_latency_seconds_bucket{backend="rule",le="0.001"}' in text
    assert 'le="30.0"' in text
    for name in ["cerebra_brain_queue_depth", "cerebra_brain_model_load_seconds", "cerebra_brain_parse_failures_total"]:
        assert name in text


def test_health_answers_while_act_is_saturated(brain_factory):
    """Large images keep the workers busy; /health must answer while /act requests are still queued
    (an ordering check, not a timing one: if /health waited behind them, none would be pending)."""
    brain = brain_factory("--backend", "rule", "--queue-size", "64", "--workers", "1")   # one process: its event loop is the subject
    rng = np.random.default_rng(0)
    noisy = rng.integers(0, 255, (1536, 2048, 3), dtype=np.uint8)  # 3.1 MP of noise: slow to decode
    body = {"instruction": "go to the white cylinder", "image_b64": jpeg_b64(noisy, 95)}
    with httpx.Client(base_url=brain.url, timeout=120) as c, concurrent.futures.ThreadPoolExecutor(8) as pool:
        futures = [pool.submit(c.post, "/act", json=body) for _ in range(24)]
        while brain.client.get("/health").json()["queue_depth"] < 4:  # wait until the queue has filled up
            assert not all(f.done() for f in futures), "the /act load finished before it could be observed"
        pending_after_probe = []
        for _ in range(5):
            assert brain.client.get("/health").status_code == 200
            pending_after_probe.append(sum(not f.done() for f in futures))
        assert all(f.result().status_code == 200 for f in futures)
    assert all(p > 0 for p in pending_after_probe), pending_after_probe


def test_overload_is_503_with_retry_after(brain_factory):
    brain = brain_factory("--backend", "rule", "--queue-size", "0", "--rule-threads", "1")
    rng = np.random.default_rng(1)
    noisy = rng.integers(0, 255, (1536, 2048, 3), dtype=np.uint8)
    body = {"instruction": "go to the white cylinder", "image_b64": jpeg_b64(noisy, 95)}
    with httpx.Client(base_url=brain.url, timeout=60) as c, concurrent.futures.ThreadPoolExecutor(6) as pool:
        codes = [f.result() for f in [pool.submit(c.post, "/act", json=body) for _ in range(6)]]
    refused = [r for r in codes if r.status_code == 503]
    assert refused and all(r.headers.get("retry-after") for r in refused)
    assert any(r.status_code == 200 for r in codes)
    assert "overload" in refused[0].json()["detail"]
    assert_still_serving(brain)


def test_api_docs_are_served_without_a_cdn(rule_brain):
    html = rule_brain.client.get("/docs").text
    assets = re.findall(r'(?:src|href)="([^"]+)"', html)
    assert any(a.endswith("swagger-ui-bundle.js") for a in assets), assets
    for a in assets:
        assert a.startswith("/"), f"{a} is not served by the brain"
        assert rule_brain.client.get(a).status_code == 200
    assert rule_brain.client.get("/openapi.json").json()["paths"]["/act"]["post"]


def _headers_only(port: int, length: int = 5000) -> socket.socket:
    """A POST /act whose headers announce a body that never comes."""
    s = socket.create_connection(("127.0.0.1", port), timeout=60)
    s.sendall(b"POST /act HTTP/1.1\r\nHost: brain\r\nContent-Type: application/json\r\n"
              b"Content-Length: %d\r\n\r\n" % length)
    return s


def _read_response(s: socket.socket) -> tuple[int, dict[str, str], bytes]:
    data = b""
    while b"\r\n\r\n" not in data:
        chunk = s.recv(65536)
        assert chunk, f"connection closed before a response: {data!r}"
        data += chunk
    head, _, body = data.partition(b"\r\n\r\n")
    lines = head.decode().split("\r\n")
    headers = {k.strip().lower(): v.strip() for k, v in (line.split(":", 1) for line in lines[1:])}
    while len(body) < int(headers.get("content-length", 0)):
        body += s.recv(65536)
    return int(lines[0].split()[1]), headers, body


def test_saturated_brain_refuses_before_reading_the_body(brain_factory):
    """With its one slot taken, the brain answers 503 + Retry-After to a request whose body never arrives:
    the refusal is decided from the request line, nothing is read or decoded."""
    brain = brain_factory("--backend", "rule", "--workers", "1", "--queue-size", "0", "--rule-threads", "1", "--body-timeout-s", "120")
    port = int(brain.url.rsplit(":", 1)[1])
    holder = _headers_only(port)   # admitted, then waits for its body: holds the only slot
    try:
        wait_until(lambda: brain.client.get("/health").json()["queue_depth"] == 1, 60, "the slot to be taken")
        refused = _headers_only(port)
        try:
            status, headers, body = _read_response(refused)
        finally:
            refused.close()
        assert status == 503 and int(headers["retry-after"]) >= 1
        assert "overloaded" in body.decode()
    finally:
        holder.close()
    wait_until(lambda: brain.client.get("/health").json()["queue_depth"] == 0, 60, "the slot to be given back")
    assert_still_serving(brain)
    text = brain.client.get("/metrics").text
    assert re.search(r'^cerebra_brain_overload_rejections_total\{backend="rule"\} 1\.0$', text, re.M)


def test_body_that_never_arrives_is_408_and_frees_the_slot(brain_factory):
    brain = brain_factory("--backend", "rule", "--workers", "1", "--queue-size", "0", "--rule-threads", "1", "--body-timeout-s", "0.5")
    s = _headers_only(int(brain.url.rsplit(":", 1)[1]))
    try:
        status, headers, body = _read_response(s)
    finally:
        s.close()
    assert status == 408 and "did not arrive" in body.decode()
    assert_still_serving(brain)


def test_act_allows_post_only(rule_brain):
    r = rule_brain.client.get("/act")
    assert r.status_code == 405 and r.headers["allow"] == "POST"


def test_labelled_series_exist_at_zero_from_start_up(brain_factory):
    """rate() and alerts work from the first scrape: every known label set is exported at 0."""
    text = brain_factory("--backend", "rule").client.get("/metrics").text
    for status in (200, 400, 408, 413, 422, 502, 503, 504):
        assert re.search(rf'^cerebra_brain_requests_total\{{backend="rule",status="{status}"\}} 0\.0$', text, re.M)
    for name in ("cerebra_brain_overload_rejections_total", "cerebra_brain_parse_failures_total"):
        assert re.search(rf'^{name}\{{backend="rule"\}} 0\.0$', text, re.M), name
    assert re.search(r'^cerebra_brain_request_latency_seconds_count\{backend="rule"\} 0\.0$', text, re.M)
    assert re.search(r'^cerebra_brain_ready\{backend="rule"\} 1\.0$', text, re.M)
