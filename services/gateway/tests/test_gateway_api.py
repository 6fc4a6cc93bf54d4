"""The gateway's HTTP API against a real cerebellum and sim (processes), plus deliberately dead upstreams."""

from __future__ import annotations

import signal
import socket
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest
from gateway_testutil import BRAIN_PATH, Gateway, Robot, StandinBrain, alertmanager_note, sse_events

from cerebra.common.polling import wait_until


@pytest.fixture(scope="module")
def gw(open_gateway: Gateway) -> Iterator[httpx.Client]:
    with httpx.Client(base_url=open_gateway.url, timeout=10) as c:
        yield c
        c.post("/stop")


def until(deadline_s: float, items: Iterator[Any]) -> Iterator[Any]:
    """Stop a stream loop with a clear failure instead of hanging when the awaited event never comes."""
    deadline = time.monotonic() + deadline_s
    for item in items:
        yield item
        if time.monotonic() > deadline:
            raise AssertionError(f"stream did not deliver the expected event within {deadline_s:.0f} s")


def test_instruction_drives_the_robot_and_stop_clears_it(gw: httpx.Client) -> None:
    r = gw.post("/instruction", json={"text": "  go to the white cylinder  "})
    assert r.status_code == 202, r.text
    ack = r.json()
    assert ack["text"] == "go to the white cylinder" and ack["id"] and ack["robot"] == "default"
    assert abs(ack["accepted_at"] - time.time()) < 60

    def moving() -> dict | None:
        s = gw.get("/status").json()
        return s if s["instruction_id"] == ack["id"] and s["source"] != "stop" else None

    s = wait_until(moving, what="the cerebellum to act on the instruction")
    assert s is not None and s["instruction"] == "go to the white cylinder"
    assert s["source"] in {"fallback", "hard_avoid", "safety_slowdown"}  # no brain in this stack
    assert s["sim_connected"] and s["loop"]["ticks"] > 0
    assert set(s["lidar"]) >= {"front_min_m", "left_min_m", "right_min_m", "obstacle_front"}
    assert {"brain_latency_ms", "brain_action_age_s", "last_twist"} <= set(s)
    assert not any(s["brain_outcomes"].values())   # no brain configured: no request of any outcome

    r = gw.post("/stop")
    assert r.status_code == 200 and r.json()["stopped"] is True
    s = wait_until(lambda: (st := gw.get("/status").json())["source"] == "stop" and st, what="stop")
    assert s["instruction"] is None
    wait_until(lambda: gw.get("/status").json()["last_twist"]["linear_x"] == 0.0, what="a zero twist")


def test_client_chosen_instruction_id_is_kept(gw: httpx.Client) -> None:
    r = gw.post("/instruction", json={"text": "turn left", "id": "my-id-1"})
    assert r.status_code == 202 and r.json()["id"] == "my-id-1"
    assert wait_until(lambda: gw.get("/status").json()["instruction_id"] == "my-id-1")


def test_an_instruction_is_a_task_to_follow_until_it_ends(gw: httpx.Client) -> None:
    r = gw.post("/instruction", json={"text": "turn left", "id": "task-1", "time_limit_s": 1.0})
    assert r.status_code == 202, r.text
    assert r.headers["location"] == "/tasks/task-1"
    assert r.json()["task"]["state"] == "accepted" and r.json()["task"]["time_limit_s"] == 1.0
    ended = wait_until(lambda: (t := gw.get("/tasks/task-1").json())["state"] == "failed" and t, 20,
                       what="the task to reach its time limit")
    assert ended["reason"] == "time limit" and ended["done_by"] == "time_limit" and not ended["active"]
    assert ended["elapsed_s"] >= 1.0 and ended["started_at"] >= ended["accepted_at"]
    assert ended["feedback"]["ticks"] > 0 and ended["feedback"]["source"] != "unknown"
    s = wait_until(lambda: (st := gw.get("/status").json())["source"] == "stop" and st, what="the robot to stop")
    assert s["instruction"] is None and s["task"]["id"] == "task-1" and s["task"]["state"] == "failed"
    # A new one supersedes the one running; stop cancels; the robot-prefixed route has its own Location.
    gw.post("/instruction", json={"text": "turn left", "id": "task-2"})
    r = gw.post("/robots/default/instruction", json={"text": "turn right", "id": "task-3"})
    assert r.headers["location"] == "/robots/default/tasks/task-3"
    assert gw.get("/tasks/task-2").json()["reason"] == "superseded by task-3"
    gw.post("/stop")
    assert gw.get(r.headers["location"]).json()["state"] == "cancelled"
    listed = gw.get("/tasks").json()["tasks"]
    assert [t["id"] for t in listed[:3]] == ["task-3", "task-2", "task-1"]
    assert gw.get("/tasks/never-set").status_code == 404
    assert gw.get("/tasks/has%20space").status_code == 422
    assert gw.post("/instruction", json={"text": "go", "time_limit_s": -1}).status_code == 422


@pytest.mark.parametrize("body, words", [
    ({"text": ""}, "empty"),
    ({"text": "   \t "}, "empty"),
    ({"text": "x" * 501}, "at most 500"),
    ({"text": "go\u0007there"}, "control character"),
    ({"text": 12}, "text"),
    ({}, "text"),
    ({"text": "go", "id": "has space"}, "id must be"),
])
def test_bad_instructions_get_422_with_a_clear_message(gw: httpx.Client, body: dict, words: str) -> None:
    r = gw.post("/instruction", json=body)
    assert r.status_code == 422
    assert words in r.json()["detail"]


@pytest.mark.parametrize("raw, words", [
    (rb'{"text": "go \ud800 there"}', "unpaired surrogate"),   # JSON allows the escape; UTF-8 cannot carry it
    (rb'{"text": "go\u2028there"}', "line separator"),
    (rb'{"text": "go \u202eereht"}', "bidirectional-text control"),
])
def test_unencodable_and_bidi_text_gets_422_not_500(gw: httpx.Client, raw: bytes, words: str) -> None:
    r = gw.post("/instruction", content=raw, headers={"Content-Type": "application/json"})
    assert r.status_code == 422, r.text
    assert words in r.json()["detail"]


def test_non_json_body_gets_422(gw: httpx.Client) -> None:
    r = gw.post("/instruction", content=b"go forward", headers={"Content-Type": "text/plain"})
    assert r.status_code == 422 and "JSON" in r.json()["detail"]
    r = gw.post("/instruction", content=b"{not json", headers={"Content-Type": "application/json"})
    assert r.status_code == 422 and "JSON" in r.json()["detail"]


def test_live_view_camera_scan_and_status_stream(gw: httpx.Client) -> None:
    r = gw.get("/camera.jpg")
    assert r.status_code == 200 and r.headers["content-type"] == "image/jpeg"
    assert r.content[:2] == b"\xff\xd8" and len(r.content) > 1000

    scan = gw.get("/scan").json()
    assert len(scan["scan"]["ranges"]) == 360
    assert scan["frame"]["has_image"] is False   # the scan feed takes no frames (the sim renders none for it)
    assert scan["scan"]["range_max"] == pytest.approx(3.5)

    with gw.stream("GET", "/camera.mjpeg") as resp:
        assert resp.headers["content-type"].startswith("multipart/x-mixed-replace")
        buf = b""
        for chunk in until(15, resp.iter_bytes()):
            buf += chunk
            if buf.count(b"\xff\xd9") >= 2:  # two whole JPEG frames
                break
        assert buf.startswith(b"--frame\r\nContent-Type: image/jpeg")

    seen: dict[str, Any] = {}
    with gw.stream("GET", "/status/stream") as resp:
        assert resp.headers["content-type"].startswith("text/event-stream")
        for event, data in until(15, sse_events(resp)):
            seen.setdefault(event, data)
            if {"status", "scan"} <= set(seen):
                break
    assert seen["status"]["robot"] == "default" and "source" in seen["status"]
    assert len(seen["scan"]["scan"]["ranges"]) == 360 and "odom" in seen["scan"]

    # closed streams are noticed (no subscriptions leak)
    def streams_closed() -> bool:
        m = gw.get("/metrics").text
        return all(f'cerebra_gateway_stream_clients{{kind="{k}"}} 0.0' in m for k in ("camera", "status"))

    wait_until(streams_closed, 20, "the gateway to notice the closed streams")


def test_status_stream_reports_a_new_instruction(gw: httpx.Client) -> None:
    with gw.stream("GET", "/status/stream?scan=false") as resp:
        events = until(15, sse_events(resp))
        first = next(d for e, d in events if e == "status")
        assert first is not None
        r = gw.post("/instruction", json={"text": "explore the arena", "id": "stream-1"})
        assert r.status_code == 202
        for event, data in events:
            assert event != "scan"
            if event == "status" and data["instruction_id"] == "stream-1":
                assert data["instruction"] == "explore the arena"
                break


def test_health_metrics_docs_and_robots(gw: httpx.Client) -> None:
    h = gw.get("/health").json()
    assert h["ok"] and h["ready"] and h["robots"]["default"]["cerebellum"]["ok"] and h["robots"]["default"]["sim"]["ok"]
    gw.post("/instruction", json={"text": "go forward"})
    gw.post("/instruction", json={"text": ""})
    m = gw.get("/metrics").text
    assert 'cerebra_gateway_instructions_total{result="accepted",robot="default"}' in m
    assert 'cerebra_gateway_requests_total{code="422",method="POST",route="/instruction"}' in m
    assert "cerebra_gateway_upstream_up" in m
    assert gw.get("/docs").status_code == 200
    paths = gw.get("/openapi.json").json()["paths"]
    assert {"/instruction", "/stop", "/status", "/robots/{robot_id}/instruction", "/robots"} <= set(paths)
    robots = gw.get("/robots").json()
    assert robots["default"] == "default" and robots["robots"][0]["live_view"] is True
    assert gw.get("/robots/default/status").json()["robot"] == "default"
    r = gw.get("/robots/nope/status")
    assert r.status_code == 404 and "nope" in r.json()["detail"]
    page = gw.get("/")
    assert page.status_code == 200 and "STOP" in page.text
    assert gw.get("/static/app.js").status_code == 200


def test_token_guards_mutations_rate_limit_guards_instructions(robot: Robot,
                                                               start_gateway: Callable[..., Gateway]) -> None:
    g = start_gateway(cerebellum_addr=robot.cerebellum_addr, sim_addr=robot.sim_addr, token="s3cret",
                      rate_limit_per_min=2, rate_limit_burst=3)
    ok = {"Authorization": "Bearer s3cret"}
    with httpx.Client(base_url=g.url, timeout=10) as c:
        for path, body in (("/instruction", {"text": "go"}), ("/stop", None), ("/robots/default/stop", None)):
            assert c.post(path, json=body).status_code == 401
            r = c.post(path, json=body, headers={"Authorization": "Bearer wrong"})
            assert r.status_code == 401 and r.headers["www-authenticate"] == "Bearer"
        assert c.get("/status").status_code == 200  # reads open by default
        assert c.get("/camera.jpg").status_code == 200
        # refused calls did not use up the rate limit: burst of 3, then 429
        codes = [c.post("/instruction", json={"text": f"go {i}"}, headers=ok).status_code for i in range(4)]
        assert codes == [202, 202, 202, 429]
        r = c.post("/instruction", json={"text": "go again"}, headers=ok)
        assert r.status_code == 429 and int(r.headers["retry-after"]) >= 1 and "a minute" in r.json()["detail"]
        assert all(c.post("/stop", headers=ok).status_code == 200 for _ in range(5))  # stop is never limited
        m = c.get("/metrics").text
        assert "cerebra_gateway_auth_failures_total 6.0" in m and "cerebra_gateway_rate_limited_total 2.0" in m


def test_forwarded_for_cannot_dodge_the_rate_limit_unless_from_a_trusted_proxy(
        robot: Robot, start_gateway: Callable[..., Gateway]) -> None:
    def codes(g: Gateway, forwarded: list[str]) -> list[int]:
        with httpx.Client(base_url=g.url, timeout=10) as c:
            return [c.post("/instruction", json={"text": "go"}, headers={"X-Forwarded-For": f}).status_code
                    for f in forwarded]

    limits = {"cerebellum_addr": robot.cerebellum_addr, "sim_addr": "", "rate_limit_per_min": 1,
              "rate_limit_burst": 3}
    claimed = [f"203.0.113.{i}" for i in range(5)]
    assert codes(start_gateway(**limits), claimed) == [202, 202, 202, 429, 429]   # keyed on the TCP peer
    behind_proxy = start_gateway(**limits, trusted_proxies="127.0.0.1")
    assert codes(behind_proxy, claimed) == [202] * 5                              # keyed on the real client
    assert codes(behind_proxy, ["198.51.100.7"] * 4) == [202, 202, 202, 429]


def _raw_status(url: str, head: str) -> int:
    """Send only a request head over a raw socket and return the status code of the answer."""
    host, port = url.removeprefix("http://").split(":")
    with socket.create_connection((host, int(port)), timeout=10) as sock:
        sock.sendall(head.encode())
        return int(sock.recv(4096).split(b" ", 2)[1])


def test_checks_run_in_order_auth_size_rate_validation(robot: Robot, start_gateway: Callable[..., Gateway]) -> None:
    g = start_gateway(cerebellum_addr=robot.cerebellum_addr, sim_addr="", token="t0k", rate_limit_per_min=0.01,
                      rate_limit_burst=3, max_body_bytes=1024)
    ok = {"Authorization": "Bearer t0k"}
    big = {"text": "x" * 2000}

    def chunked() -> Iterator[bytes]:
        for _ in range(8):
            yield b" " * 256

    with httpx.Client(base_url=g.url, timeout=10) as c:
        def post(body: Any = None, headers: dict | None = None, **kw: Any) -> httpx.Response:
            return c.post("/instruction", json=body, headers=headers, **kw)

        assert post(big).status_code == 401                                   # auth before size
        r = post(big, ok)
        assert r.status_code == 413 and "1024 bytes" in r.json()["detail"]    # size
        assert post(None, {**ok, "Content-Type": "application/json"}, content=chunked()).status_code == 413
        # a declared 20 MB body is refused before a byte of it is sent
        head = (f"POST /instruction HTTP/1.1\r\nHost: gw\r\nAuthorization: Bearer t0k\r\n"
                f"Content-Type: application/json\r\nContent-Length: {20 * 1024 * 1024}\r\n\r\n")
        assert _raw_status(g.url, head) == 413
        # none of those used a rate token; a 422 does (validation comes after the rate limit)
        assert post({"text": ""}, ok).status_code == 422
        assert [post({"text": "go"}, ok).status_code for _ in range(3)] == [202, 202, 429]
        assert post({"text": ""}, ok).status_code == 429                      # rate before validation
        assert post(big, ok).status_code == 413                               # size before rate
        assert post(big).status_code == 401                                   # auth first


def test_alertmanager_webhook_keeps_the_firing_alerts(robot: Robot, start_gateway: Callable[..., Gateway]) -> None:
    g = start_gateway(cerebellum_addr=robot.cerebellum_addr, sim_addr="", token="am-token", max_body_bytes=4096)
    ok = {"Authorization": "Bearer am-token"}   # what Alertmanager's http_config.authorization sends
    fire = alertmanager_note(("CerebellumOverruns", "warning", "firing", "control loop overruns"),
                             ("BrainDown", "critical", "firing", "brain unreachable for 1m"))
    with httpx.Client(base_url=g.url, timeout=10) as c:
        assert c.post("/alerts/webhook", json=fire).status_code == 401
        r = c.post("/alerts/webhook", json=fire, headers=ok)
        assert r.status_code == 200 and r.json() == {"firing": 2}
        assert c.get("/alerts").json() == {"alerts": [   # reads open by default; most severe first
            {"name": "BrainDown", "severity": "critical", "summary": "brain unreachable for 1m",
             "since": "2026-12-15T13:08:45.828Z"},
            {"name": "CerebellumOverruns", "severity": "warning", "summary": "control loop overruns",
             "since": "2026-12-15T13:08:45.828Z"}]}
        resolved = alertmanager_note(("BrainDown", "critical", "resolved", "brain unreachable for 1m"))
        assert c.post("/alerts/webhook", json=resolved, headers=ok).json() == {"firing": 1}
        assert [a["name"] for a in c.get("/alerts").json()["alerts"]] == ["CerebellumOverruns"]
        big = alertmanager_note(*[(f"A{i}", "info", "firing", "x" * 100) for i in range(40)])
        assert c.post("/alerts/webhook", json=big, headers=ok).status_code == 413
        r = c.post("/alerts/webhook", json={**fire, "version": "3"}, headers=ok)
        assert r.status_code == 422 and "version" in r.json()["detail"]
        assert len(c.get("/alerts").json()["alerts"]) == 1


def test_token_reads_guards_reads_but_not_health(robot: Robot, start_gateway: Callable[..., Gateway]) -> None:
    g = start_gateway(cerebellum_addr=robot.cerebellum_addr, sim_addr=robot.sim_addr, token="s3cret",
                      token_reads="true")
    with httpx.Client(base_url=g.url, timeout=10) as c:
        assert c.get("/status").status_code == 401
        assert c.get("/robots").status_code == 401
        assert c.get("/alerts").status_code == 401
        assert c.get("/brain/debug").status_code == 401
        assert c.get("/brain/debug?token=s3cret").status_code == 200  # the page's poll
        assert c.get("/status", headers={"Authorization": "Bearer s3cret"}).status_code == 200
        assert c.get("/camera.jpg?token=s3cret").status_code == 200  # <img>/EventSource cannot send headers
        assert c.get("/camera.jpg?token=nope").status_code == 401
        assert c.get("/health").status_code == 200 and c.get("/metrics").status_code == 200
        assert c.get("/").status_code == 200  # the page itself holds no data


def frames_sent_to_gateways(robot: Robot) -> float:
    series = 'cerebra_sim_frames_sent_total{camera="front",subscriber="gateway"} '
    text = httpx.get(robot.sim_metrics + "/metrics", timeout=5).text
    return float(next(line for line in text.splitlines() if line.startswith(series)).rsplit(" ", 1)[1])


def test_the_sim_sends_the_gateway_frames_only_while_a_camera_client_is_connected(
        robot: Robot, start_gateway: Callable[..., Gateway]) -> None:
    g = start_gateway(cerebellum_addr=robot.cerebellum_addr, sim_addr=robot.sim_addr, rate_limit_per_min=0)
    with httpx.Client(base_url=g.url, timeout=10) as c:
        def quiet() -> tuple[float] | None:   # no other gateway's camera client still lingering
            n = frames_sent_to_gateways(robot)
            time.sleep(1.2)
            return (n,) if frames_sent_to_gateways(robot) == n else None

        (before,) = wait_until(quiet, 20, "no camera frames flowing to any gateway")
        scans = 0
        with c.stream("GET", "/status/stream") as resp:   # the page's lidar view: no images
            for event, _ in until(15, sse_events(resp)):
                scans += event == "scan"
                if scans >= 5:
                    break
        assert c.get("/scan").json()["frame"]["has_image"] is False
        assert frames_sent_to_gateways(robot) == before
        with c.stream("GET", "/camera.mjpeg") as resp:
            buf = b""
            for chunk in until(15, resp.iter_bytes()):
                buf += chunk
                if buf.count(b"\xff\xd9") >= 3:
                    break
        assert frames_sent_to_gateways(robot) >= before + 3
        time.sleep(2.0)   # the camera subscription outlives its last client by 1 s
        after = frames_sent_to_gateways(robot)
        time.sleep(1.0)
        assert frames_sent_to_gateways(robot) == after   # closed: no more frames for the gateway


def test_brain_debug_is_null_while_the_brain_has_sent_none(gw: httpx.Client) -> None:
    # the session's robot runs without a brain: nothing to show, but the episode is named
    episode = gw.get("/status").json()["episode_id"]
    for path in ("/brain/debug", "/robots/default/brain/debug"):
        r = gw.get(path)
        assert r.status_code == 200, r.text
        assert r.json()["debug"] is None and r.json()["episode_id"] == episode and r.json()["robot"] == "default"
    assert gw.get("/robots/nope/brain/debug").status_code == 404


def test_brain_debug_shows_what_the_brain_thinks(thinking_robot: tuple[Robot, StandinBrain],
                                                 start_gateway: Callable[..., Gateway]) -> None:
    robot, brain = thinking_robot
    g = start_gateway(cerebellum_addr=robot.cerebellum_addr, sim_addr=robot.sim_addr, rate_limit_per_min=0)
    with httpx.Client(base_url=g.url, timeout=10) as c:
        assert c.post("/instruction", json={"text": "explore the arena"}).status_code == 202
        try:
            body = wait_until(lambda: (b := c.get("/brain/debug").json())["debug"] and b, 60,
                              "the brain's debug object to reach the gateway", interval_s=0.3)
            episode = c.get("/status").json()["episode_id"]
        finally:
            c.post("/stop")
    assert body["debug"]["path"] == BRAIN_PATH and body["debug"]["target"] == [1.0, 1.0]
    assert body["debug"]["map"] == brain.debug["map"]  # the PNG passed on byte for byte
    assert body["episode_id"] == episode and body["sim_time"] > 0 and brain.requests > 0


@pytest.fixture(scope="module")
def fleet(robot: Robot, dead_addr: str, silent_addr: str,
          start_gateway: Callable[..., Gateway]) -> Iterator[httpx.Client]:
    """r0 is the real robot, r1 has nothing listening, r2 accepts connections and never answers."""
    g = start_gateway(robots=f"r0={robot.cerebellum_addr}|{robot.sim_addr},r1={dead_addr}|{dead_addr},"
                             f"r2={silent_addr}|{silent_addr},r3={robot.cerebellum_addr}",
                      upstream_timeout_s=0.5)
    with httpx.Client(base_url=g.url, timeout=10) as c:
        yield c


def test_fleet_addresses_robots_by_id(fleet: httpx.Client) -> None:
    c = fleet
    listing = c.get("/robots").json()
    assert listing["default"] == "r0"
    assert [(r["id"], r["live_view"]) for r in listing["robots"]] == [
        ("r0", True), ("r1", True), ("r2", True), ("r3", False)]
    r = c.post("/robots/r0/instruction", json={"text": "turn right", "id": "fleet-1"})
    assert r.status_code == 202 and r.json()["robot"] == "r0"
    assert wait_until(lambda: c.get("/robots/r0/status").json()["instruction_id"] == "fleet-1")
    assert c.get("/status").json()["robot"] == "r0"  # bare paths = the default robot
    r = c.get("/robots/r3/camera.jpg")
    assert r.status_code == 404 and "no live view" in r.json()["detail"]
    assert c.post("/robots/r0/stop").status_code == 200
    m = c.get("/metrics").text
    assert 'cerebra_gateway_requests_total{code="202",method="POST",route="/robots/{robot_id}/instruction"}' in m


def test_dead_upstreams_give_503_naming_them_fast(fleet: httpx.Client, dead_addr: str) -> None:
    c = fleet
    for method, path, body in (("GET", "/robots/r1/status", None), ("POST", "/robots/r1/instruction", {"text": "go"}),
                               ("POST", "/robots/r1/stop", None), ("GET", "/robots/r1/brain/debug", None)):
        t0 = time.monotonic()
        r = c.request(method, path, json=body)
        assert time.monotonic() - t0 < 5.0
        assert r.status_code == 503
        assert r.json()["upstream"] == "cerebellum" and r.json()["robot"] == "r1" and dead_addr in r.json()["detail"]
    r = c.get("/robots/r1/camera.jpg")
    assert r.status_code == 503 and "sim" in r.json()["detail"]
    with c.stream("GET", "/robots/r1/status/stream") as resp:
        event, data = next(sse_events(resp))
    assert event == "upstream" and data["ok"] is False
    assert 'cerebra_gateway_upstream_errors_total{code="UNAVAILABLE",robot="r1",upstream="cerebellum"}' \
        in c.get("/metrics").text


def test_hung_upstream_times_out_instead_of_hanging(fleet: httpx.Client) -> None:
    t0 = time.monotonic()
    r = fleet.get("/robots/r2/status")
    assert time.monotonic() - t0 < 5.0
    assert r.status_code == 503 and r.json()["upstream"] == "cerebellum" and r.json()["robot"] == "r2"
    t0 = time.monotonic()
    assert fleet.get("/robots/r2/camera.jpg").status_code == 503
    assert time.monotonic() - t0 < 8.0


def test_health_names_the_robots_that_are_down(fleet: httpx.Client) -> None:
    t0 = time.monotonic()
    h = fleet.get("/health")
    assert time.monotonic() - t0 < 5.0
    robots = h.json()["robots"]
    assert h.status_code == 200 and h.json()["ready"] is False
    assert robots["r0"]["cerebellum"]["ok"] and robots["r0"]["sim"]["ok"]
    assert not robots["r1"]["cerebellum"]["ok"] and not robots["r2"]["sim"]["ok"]
    assert robots["r3"]["sim"] is None
    assert fleet.get("/health?strict=true").status_code == 503


def test_gateway_follows_a_cerebellum_restart(robot: Robot, gw: httpx.Client) -> None:
    """The cerebellum goes down and comes back on the same port: 503 meanwhile, then the same gateway recovers."""
    try:
        with gw.stream("GET", "/status/stream?scan=false") as resp:
            events = until(90, sse_events(resp))
            next(e for e, _ in events if e == "status")   # StopIteration (a failure) if none comes
            robot.cerebellum.stop()
            r = gw.get("/status")
            assert r.status_code == 503 and r.json()["upstream"] == "cerebellum"
            down = next(d for e, d in events if e == "upstream")
            assert down["ok"] is False and robot.cerebellum_addr in down["detail"]
            robot.cerebellum.start().wait_ready(60)
            back = next(d for e, d in events if e == "upstream")
            assert back["ok"] is True
            next(e for e, _ in events if e == "status")
    finally:   # the robot is shared by the module's later tests: never leave it without a cerebellum
        if not robot.cerebellum.alive():
            robot.cerebellum.start().wait_ready(60)
    assert wait_until(lambda: gw.get("/status").status_code == 200, 10, "GET /status to work again")
    assert gw.post("/instruction", json={"text": "go forward"}).status_code == 202


def test_metrics_export_every_known_label_set_at_zero_from_the_start(
        dead_addr: str, start_gateway: Callable[..., Gateway]) -> None:
    """Prometheus' increase() misses the first event of a series that appears with it
    ("instructions (last hour)" read 0 after one instruction)."""
    g = start_gateway(robots=f"r0={dead_addr}|{dead_addr},r1={dead_addr}")
    with httpx.Client(base_url=g.url, timeout=10) as c:
        m = c.get("/metrics").text
        for line in ('cerebra_gateway_instructions_total{result="accepted",robot="r0"} 0.0',
                     'cerebra_gateway_instructions_total{result="upstream_error",robot="r1"} 0.0',
                     'cerebra_gateway_stops_total{result="ok",robot="r1"} 0.0',
                     'cerebra_gateway_upstream_errors_total{code="UNAVAILABLE",robot="r0",upstream="sim"} 0.0',
                     'cerebra_gateway_requests_total{code="202",method="POST",route="/robots/{robot_id}/instruction"} 0.0',
                     'cerebra_gateway_requests_total{code="200",method="GET",route="/status"} 0.0',
                     'cerebra_gateway_requests_total{code="200",method="GET",route="/brain/debug"} 0.0',
                     'cerebra_gateway_upstream_seconds_count{method="GetBrainDebug",upstream="cerebellum"} 0.0',
                     'cerebra_gateway_stream_clients{kind="camera"} 0.0'):
            assert line in m, line
        assert 'robot="r1",upstream="sim"' not in m   # r1 has no sim
        assert c.post("/robots/r1/instruction", json={"text": "go"}).status_code == 503
        m = c.get("/metrics").text
        assert 'cerebra_gateway_instructions_total{result="upstream_error",robot="r1"} 1.0' in m
        assert 'cerebra_gateway_instructions_total{result="accepted",robot="r1"} 0.0' in m


def test_sigterm_ends_open_streams_and_exits_cleanly(dead_addr: str, start_gateway: Callable[..., Gateway],
                                                    tmp_path: Path) -> None:
    with open(tmp_path / "gateway.log", "w") as log:
        g = start_gateway(log=log, cerebellum_addr=dead_addr, sim_addr=dead_addr)
        with httpx.Client(base_url=g.url, timeout=20) as c, c.stream("GET", "/status/stream") as resp:
            events = sse_events(resp)
            assert next(events)[0] == "upstream"
            g.proc.signal(signal.SIGTERM)
            list(events)  # returns when the stream ends; the log check below shows the gateway ended it itself
        assert g.proc.proc is not None and g.proc.proc.wait(20) == 0   # a requested stop is not a failure
        wait_until(lambda: "Finished server process" in (tmp_path / "gateway.log").read_text(), 10, "the last log line")
    assert "graceful shutdown exceeded" not in (tmp_path / "gateway.log").read_text()
