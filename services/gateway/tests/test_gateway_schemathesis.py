"""The OpenAPI document tells the truth: schemathesis (every check) against a real gateway in front of a
real cerebellum and sim, plus the two endless streams, which a fuzzer cannot finish, read by hand."""

from __future__ import annotations

import subprocess
from collections.abc import Callable, Iterator
from pathlib import Path

import httpx
import pytest
from gateway_testutil import ALERTS_TOKEN, Gateway, Robot, sse_events

from cerebra.common.polling import wait_until
from cerebra.common.procs import console_script

STREAMS = r"(/status/stream|/camera\.mjpeg)$"


@pytest.fixture(scope="module")
def gw(open_gateway: Gateway) -> Iterator[httpx.Client]:
    with httpx.Client(base_url=open_gateway.url, timeout=10) as c:
        yield c
        c.post("/stop")  # the fuzzer leaves some random instruction set


def test_schemathesis_all_checks_pass(robot: Robot, start_gateway: Callable[..., Gateway], tmp_path: Path) -> None:
    # A long upstream deadline: on a busy machine a slow answer would be a (documented) 503, which the
    # not_a_server_error check still counts as a failure.
    # The alert webhook always needs its own credential (given as the one header; no write token is set).
    g = start_gateway(cerebellum_addr=robot.cerebellum_addr, sim_addr=robot.sim_addr, rate_limit_per_min=0,
                      upstream_timeout_s=10, alerts_token=ALERTS_TOKEN)
    argv = [console_script("schemathesis"), "run", f"{g.url}/openapi.json", "--checks", "all",
            "-H", f"Authorization: Bearer {ALERTS_TOKEN}",
            "--max-examples", "8", "--max-time", "20", "--seed", "1", "--workers", "1",
            "--exclude-path-regex", STREAMS, "--request-timeout", "30", "--generation-database", "none",
            "--no-color"]
    proc = subprocess.run(argv, cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stdout[-6000:] + proc.stderr[-2000:]
    assert "No issues found" in proc.stdout, proc.stdout[-3000:]


def _documented_type(spec: dict, path: str) -> str:
    return next(iter(spec["paths"][path]["get"]["responses"]["200"]["content"]))


@pytest.mark.parametrize("prefix, template", [("", ""), ("/robots/default", "/robots/{robot_id}")])
def test_streams_send_their_documented_content_and_end_when_left(gw: httpx.Client, prefix: str,
                                                                template: str) -> None:
    spec = gw.get("/openapi.json").json()
    with gw.stream("GET", f"{prefix}/status/stream") as resp:
        assert resp.status_code == 200
        assert resp.headers["content-type"].startswith(_documented_type(spec, f"{template}/status/stream"))
        kinds = set()
        for event, data in sse_events(resp):
            kinds.add(event)
            assert data["robot"] == "default"
            if {"status", "scan"} <= kinds:
                break
    with gw.stream("GET", f"{prefix}/camera.mjpeg") as resp:
        assert resp.status_code == 200
        assert resp.headers["content-type"].startswith(_documented_type(spec, f"{template}/camera.mjpeg"))
        buf = b""
        for chunk in resp.iter_bytes():
            buf += chunk
            if buf.count(b"--frame\r\n") >= 3:
                break
        assert buf.startswith(b"--frame\r\nContent-Type: image/jpeg\r\nContent-Length: ")

    def left() -> bool:
        m = gw.get("/metrics").text
        return all(f'cerebra_gateway_stream_clients{{kind="{k}"}} 0.0' in m for k in ("camera", "status"))

    wait_until(left, 20, "the gateway to notice the streams were left")


def test_stream_errors_match_their_documented_schema(gw: httpx.Client) -> None:
    spec = gw.get("/openapi.json").json()
    r = gw.get("/status/stream?scan=maybe")
    assert r.status_code == 422 and "422" in spec["paths"]["/status/stream"]["get"]["responses"]
    assert isinstance(r.json()["detail"], str) and r.json()["errors"][0]["loc"] == ["query", "scan"]
    r = gw.get("/robots/nope/camera.mjpeg")
    assert r.status_code == 404 and "404" in spec["paths"]["/robots/{robot_id}/camera.mjpeg"]["get"]["responses"]
