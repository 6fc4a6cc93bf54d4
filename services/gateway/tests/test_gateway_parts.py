"""The app's parts one at a time, in-process (no sim, no cerebellum): dependencies, streams, routes."""

from __future__ import annotations

import asyncio
import json
from collections.abc import AsyncIterator
from typing import Any, cast

import httpx
import pytest
from fastapi import FastAPI, HTTPException, Request
from fastapi.exceptions import RequestValidationError

from cerebra.common.robot import MOBILE_BASE
from cerebra.gateway.alerts import AlertBoard, AlertmanagerAlert, AlertmanagerWebhook
from cerebra.gateway.app import create_app
from cerebra.gateway.body import decode_json, validate_model
from cerebra.gateway.context import GatewayContext
from cerebra.gateway.deps import Access, RobotLookup
from cerebra.gateway.models import TEXT_PATTERN, InstructionIn
from cerebra.gateway.routes import robot_router, robots_listing
from cerebra.gateway.settings import GatewaySettings
from cerebra.gateway.streams import StreamConfig, mjpeg_part, status_events
from cerebra.gateway.upstream import Feed, RobotLink
from cerebra.v1 import cerebellum_pb2


def _request(authorization: str | None = None, client: str = "10.0.0.1") -> Request:
    headers = [(b"authorization", authorization.encode())] if authorization else []
    return Request({"type": "http", "method": "POST", "path": "/instruction", "headers": headers,
                    "query_string": b"", "client": (client, 40000)})


def _ctx(**settings: Any) -> GatewayContext:
    return GatewayContext.build(GatewaySettings(**settings))


def test_access_checks_the_token_and_counts_refusals() -> None:
    ctx = _ctx(token="s3cret", token_reads=True)
    access = Access(ctx.settings, ctx.metrics, ctx.limiter)
    access.require_write(_request("Bearer s3cret"))
    access.require_read(_request(), token="s3cret")
    for call in (lambda: access.require_write(_request("Bearer nope")), lambda: access.require_read(_request())):
        with pytest.raises(HTTPException) as exc:
            call()
        assert exc.value.status_code == 401 and exc.value.headers == {"WWW-Authenticate": "Bearer"}
    assert ctx.metrics.registry.get_sample_value("cerebra_gateway_auth_failures_total") == 2


def test_rate_limit_is_per_client_and_says_when_to_retry() -> None:
    ctx = _ctx(rate_limit_per_min=6, rate_limit_burst=1)
    access = Access(ctx.settings, ctx.metrics, ctx.limiter)
    access.rate_limit(_request(client="10.0.0.1"))
    access.rate_limit(_request(client="10.0.0.2"))
    with pytest.raises(HTTPException) as exc:
        access.rate_limit(_request(client="10.0.0.1"))
    assert exc.value.status_code == 429 and exc.value.headers is not None
    assert int(exc.value.headers["Retry-After"]) >= 9 and "at most 6 a minute" in exc.value.detail


def test_robot_lookup_names_the_known_robots_for_an_unknown_one() -> None:
    ctx = _ctx(robots="a=h:1,b=h:2", default_robot="b")
    lookup = RobotLookup(ctx.links, ctx.default_id)
    assert lookup.default_link().id == "b" and lookup.path_link("a").id == "a"
    with pytest.raises(HTTPException) as exc:
        lookup.path_link("zz")
    assert exc.value.status_code == 404 and "['a', 'b']" in exc.value.detail


async def _first_events(gen: AsyncIterator[bytes], n: int) -> list[bytes]:
    out = []
    async for chunk in gen:
        out.append(chunk)
        if len(out) == n:
            break
    return out


def test_status_events_announce_the_upstream_then_its_status() -> None:
    async def source() -> AsyncIterator[cerebellum_pb2.Status]:
        yield cerebellum_pb2.Status(instruction="turn left", source=cerebellum_pb2.BRAIN)
        await asyncio.Event().wait()  # a quiet stream after its first value

    async def run() -> list[bytes]:
        ctx = _ctx(sim_addr="")
        link = ctx.links["default"]
        link.status_feed = Feed("test", source)
        try:
            return await _first_events(status_events(link, True, StreamConfig(ctx.metrics, ctx.closing, 0.0)), 3)
        finally:
            await link.status_feed.close()

    retry, upstream, status = asyncio.run(run())
    assert retry == b"retry: 2000\n\n"
    assert upstream.startswith(b"event: upstream\n") and b'"ok":true' in upstream
    assert status.startswith(b"event: status\n") and b'"source":"brain"' in status and b"turn left" in status


def test_status_events_end_when_the_gateway_closes() -> None:
    async def source() -> AsyncIterator[cerebellum_pb2.Status]:
        while True:
            yield cerebellum_pb2.Status()
            await asyncio.sleep(0.01)

    async def run() -> list[bytes]:
        ctx = _ctx(sim_addr="")
        link = ctx.links["default"]
        link.status_feed = Feed("test", source)
        ctx.begin_shutdown()
        try:
            return [c async for c in status_events(link, False, StreamConfig(ctx.metrics, ctx.closing, 0.0))]
        finally:
            await link.status_feed.close()

    assert asyncio.run(run()) == [b"retry: 2000\n\n"]


def test_mjpeg_part_frames_one_jpeg() -> None:
    assert mjpeg_part(b"\xff\xd8ab\xff\xd9") == (b"--frame\r\nContent-Type: image/jpeg\r\nContent-Length: 6\r\n\r\n"
                                                 b"\xff\xd8ab\xff\xd9\r\n")


class _Cerebellum:
    """Answers like the cerebellum's SetInstruction/Stop/GetStatus (text trimmed, ack echoes the id)."""

    id = "r9"
    obs_feed = None
    camera_feed = None

    def __init__(self) -> None:
        self.status = cerebellum_pb2.Status()

    async def set_instruction(self, text: str, instruction_id: str = "",
                              time_limit_s: float = 0.0) -> cerebellum_pb2.InstructionAck:
        self.status = cerebellum_pb2.Status(instruction=text.strip(), instruction_id=instruction_id)
        task = cerebellum_pb2.Task(id=instruction_id, text=text.strip(), state=cerebellum_pb2.TASK_ACCEPTED,
                                   accepted_at=1.0e9, time_limit_s=time_limit_s or 300.0)
        return cerebellum_pb2.InstructionAck(id=instruction_id, text=text.strip(), accepted_at=1.0e9, task=task)

    async def stop(self) -> cerebellum_pb2.InstructionAck:
        self.status = cerebellum_pb2.Status(source=cerebellum_pb2.STOP)
        return cerebellum_pb2.InstructionAck(accepted_at=1.0e9)

    async def get_status(self) -> cerebellum_pb2.Status:
        return self.status


def test_robot_router_sets_reads_and_stops_through_its_link() -> None:
    ctx = _ctx(rate_limit_per_min=0)
    link = _Cerebellum()
    app = FastAPI()
    app.include_router(robot_router(ctx, Access(ctx.settings, ctx.metrics, ctx.limiter),
                                   lambda: cast(RobotLink, link)))

    async def run() -> None:
        async with httpx.AsyncClient(transport=httpx.ASGITransport(app), base_url="http://gw") as c:
            r = await c.post("/instruction", json={"text": " go forward ", "id": "u-1", "time_limit_s": 12})
            ack = r.json()
            task = ack.pop("task")
            assert r.status_code == 202 and ack == {"id": "u-1", "text": "go forward", "accepted_at": 1.0e9,
                                                    "robot": "r9"}
            assert r.headers["location"] == "/tasks/u-1"
            assert (task["id"], task["state"], task["active"], task["time_limit_s"]) == ("u-1", "accepted", True, 12.0)
            assert task["reason"] is None and task["started_at"] is None and task["robot"] == "r9"
            assert (await c.get("/status")).json()["instruction"] == "go forward"
            assert (await c.post("/stop")).json() == {"stopped": True, "robot": "r9", "at": 1.0e9}
            assert (await c.get("/status")).json()["source"] == "stop"
            r = await c.get("/camera.jpg")
            assert r.status_code == 404 and "no live view" in r.json()["detail"]

    asyncio.run(run())


def test_robots_listing_gives_the_base_geometry_the_page_draws() -> None:
    listing = robots_listing(_ctx(robots="a=h:1|h:2,b=h:3"))
    assert [(r["id"], r["live_view"], r["default"]) for r in listing["robots"]] == [("a", True, True),
                                                                                   ("b", False, False)]
    assert listing["base"]["footprint"]["x_max"] == MOBILE_BASE.footprint.x_max
    assert listing["base"]["hard_avoid_m"] == MOBILE_BASE.hard_avoid_m


def test_body_decoding_names_what_is_wrong() -> None:
    assert decode_json(b"", "application/json") is None
    assert decode_json(b'{"text": "go"}', None) == {"text": "go"}                    # no Content-Type: JSON
    assert decode_json(b"go", "text/plain") == b"go"                                 # the model refuses bytes
    with pytest.raises(RequestValidationError) as exc:
        decode_json(b"{not json", "application/merge-patch+json")
    assert exc.value.errors()[0]["type"] == "json_invalid"
    with pytest.raises(HTTPException) as http:
        decode_json(b"\xff\xfe\xfa", "application/json")
    assert http.value.status_code == 400
    for data, kind in ((None, "missing"), (b"go", "model_attributes_type"), ({"text": 5}, "string_type")):
        with pytest.raises(RequestValidationError) as exc:
            validate_model(InstructionIn, data)
        assert exc.value.errors()[0]["type"] == kind and exc.value.errors()[0]["loc"][0] == "body"
    assert validate_model(InstructionIn, {"text": " go "}).text == "go"


def test_openapi_documents_the_instruction_body_with_its_rule() -> None:
    spec = create_app(GatewaySettings()).openapi()
    body = spec["paths"]["/instruction"]["post"]["requestBody"]
    schema = body["content"]["application/json"]["schema"]
    assert body["required"] and schema["required"] == ["text"]
    assert schema["properties"]["text"]["minLength"] == 1 and schema["properties"]["text"]["pattern"] == TEXT_PATTERN


def _alert(name: str, severity: str, status: str, fingerprint: str = "") -> AlertmanagerAlert:
    return AlertmanagerAlert(status=status, labels={"alertname": name, "severity": severity},  # type: ignore[arg-type]
                             annotations={"description": f"{name} happened"}, startsAt="2026-12-15T10:00:00Z",
                             fingerprint=fingerprint)


def test_alert_board_keeps_firing_alerts_and_forgets_resolved_ones() -> None:
    board = AlertBoard(max_alerts=3)
    note = AlertmanagerWebhook(version="4", status="firing", alerts=[
        _alert("Slow", "warning", "firing"), _alert("Down", "critical", "firing", "f1"), _alert("Odd", "", "firing")])
    assert board.apply(note) == 3
    assert [(a.name, a.severity) for a in board.firing()] == [("Down", "critical"), ("Slow", "warning"), ("Odd", "")]
    assert board.firing()[0].summary == "Down happened"   # the description when there is no summary
    assert board.apply(AlertmanagerWebhook(version="4", status="resolved",
                                           alerts=[_alert("Down", "critical", "resolved", "f1")])) == 2
    assert board.apply(AlertmanagerWebhook(version="4", status="firing",
                                           alerts=[_alert(f"N{i}", "info", "firing") for i in range(3)])) == 3
    assert [a.name for a in board.firing()] == ["N0", "N1", "N2"]   # bounded: the oldest notified went


@pytest.mark.parametrize("value", [False, True, -1, 1.5, "2"])
def test_the_webhook_refuses_a_truncated_alerts_count_that_is_no_integer(value):
    """The schema says integer >= 0; JSON false (or a float, a string, a negative) must not pass as one."""
    from pydantic import ValidationError

    with pytest.raises(ValidationError):
        AlertmanagerWebhook.model_validate_json(json.dumps({"version": "4", "status": "firing", "alerts": [],
                                                            "truncatedAlerts": value}))
    for fine in ("3", "3.0"):   # JSON Schema's integer: 3.0 is one
        assert AlertmanagerWebhook.model_validate_json('{"version": "4", "status": "firing", "alerts": [], '
                                                       f'"truncatedAlerts": {fine}}}').truncatedAlerts == 3
