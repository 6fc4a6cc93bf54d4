"""The gateway's routes: one router per way of naming a robot, and the fleet/ops routes.

No `from __future__ import annotations` here: FastAPI must see the local `LinkDep` alias itself.
"""

import asyncio
import logging
import time
import uuid
from collections.abc import Callable
from pathlib import Path as FsPath
from typing import Annotated, Any

import grpc
from fastapi import APIRouter, Depends, HTTPException, Path, Query, Request
from fastapi.responses import FileResponse, JSONResponse, Response, StreamingResponse
from prometheus_client import CONTENT_TYPE_LATEST, generate_latest

from cerebra.common.robot import MOBILE_BASE
from cerebra.gateway import responses
from cerebra.gateway.alerts import AlertmanagerWebhook, AlertsOut, WebhookAck
from cerebra.gateway.body import json_model, request_body_doc, size_limit
from cerebra.gateway.context import GatewayContext
from cerebra.gateway.convert import (
    brain_debug_to_dict,
    observation_to_dict,
    robot_spec_to_dict,
    status_to_dict,
    task_to_dict,
)
from cerebra.gateway.deps import Access
from cerebra.gateway.models import (
    ID_PATTERN,
    BrainDebugOut,
    InstructionAccepted,
    InstructionIn,
    Stopped,
    TaskListOut,
    TaskOut,
)
from cerebra.gateway.streams import StreamConfig, latest_camera_frame, latest_observation, mjpeg_frames, status_events
from cerebra.gateway.upstream import RobotLink, UpstreamError

log = logging.getLogger("cerebra.gateway")
STATIC_DIR = FsPath(__file__).parent / "static"
VERSION = "0.1.0"
CameraName = Annotated[str | None, Query(
    max_length=64, description="camera name (GET /spec `cameras`), e.g. `agentview` or `robot0_eye_in_hand` on "
                               "the arm, `front` on the mobile base; default: the robot's first camera")]


def robot_router(ctx: GatewayContext, access: Access, get_link: Callable[..., RobotLink]) -> APIRouter:
    """Instruction, stop, status and live view of the robot that `get_link` resolves."""
    router = APIRouter(responses=responses.ROBOT_ROUTES)
    LinkDep = Annotated[RobotLink, Depends(get_link)]  # noqa: N806
    metrics = ctx.metrics
    streams = StreamConfig(metrics, ctx.closing, ctx.min_interval_s)
    obs_timeout_s = max(2.0, 2 * ctx.settings.upstream_timeout_s)
    read = [Depends(access.require_read)]
    body_limit = size_limit(ctx.settings.max_body_bytes)

    @router.post("/instruction", status_code=202, response_model=InstructionAccepted,
                 dependencies=[Depends(access.require_write), Depends(body_limit), Depends(access.rate_limit)],
                 openapi_extra=request_body_doc(InstructionIn), responses=responses.INSTRUCTION)
    async def post_instruction(link: LinkDep, body: Annotated[InstructionIn, Depends(json_model(InstructionIn))],
                               request: Request, response: Response) -> InstructionAccepted:
        """Set the instruction: a new task (the current one ends cancelled, superseded). The answer carries the
        task; its URL (GET .../tasks/{id}) is the `Location` header.

        Checks, in this order: token (401), body size (413), rate limit (429), robot (404), body (400/422)."""
        try:
            ack = await link.set_instruction(body.text, body.id or uuid.uuid4().hex[:12], body.time_limit_s or 0.0)
        except UpstreamError:
            metrics.instructions.labels(link.id, "upstream_error").inc()
            raise
        metrics.instructions.labels(link.id, "accepted").inc()
        log.info("robot %s: instruction %s %r", link.id, ack.id, ack.text)
        response.headers["Location"] = request.url.path.removesuffix("instruction") + f"tasks/{ack.id}"
        task = TaskOut(**task_to_dict(link.id, ack.task)) if ack.HasField("task") else None
        return InstructionAccepted(id=ack.id, text=ack.text, accepted_at=ack.accepted_at or time.time(),
                                   robot=link.id, task=task)

    @router.get("/tasks/{task_id}", response_model=TaskOut, dependencies=read,
                responses={**responses.READ, 502: responses.REFUSED})
    async def get_task(link: LinkDep, task_id: Annotated[str, Path(pattern=ID_PATTERN, max_length=64)]
                       ) -> dict[str, Any]:
        """One task: its state (accepted, running, succeeded, failed, cancelled, interrupted), reason, times and
        feedback. 404 when the robot does not know it (it keeps the most recent ones, --task-history)."""
        try:
            return task_to_dict(link.id, await link.get_task(task_id))
        except UpstreamError as err:
            if err.code == grpc.StatusCode.NOT_FOUND:
                raise HTTPException(404, f"robot {link.id!r} has no task {task_id!r} among its recent ones") from None
            raise

    @router.get("/tasks", response_model=TaskListOut, dependencies=read, responses=responses.READ)
    async def list_tasks(link: LinkDep) -> dict[str, Any]:
        """The recent tasks, newest first (the current one included)."""
        tasks = await link.list_tasks()
        return {"tasks": [task_to_dict(link.id, t) for t in tasks.tasks], "robot": link.id}

    @router.post("/stop", response_model=Stopped, dependencies=[Depends(access.require_write), Depends(body_limit)],
                 responses=responses.WRITE)
    async def post_stop(link: LinkDep) -> Stopped:
        """Clear the instruction: the robot stops on the next control tick, and the task ends cancelled
        ("stopped"). Never rate-limited."""
        try:
            ack = await link.stop()
        except UpstreamError:
            metrics.stops.labels(link.id, "upstream_error").inc()
            raise
        metrics.stops.labels(link.id, "ok").inc()
        log.info("robot %s: stop", link.id)
        return Stopped(robot=link.id, at=ack.accepted_at or time.time())

    @router.get("/status", dependencies=read, responses=responses.READ)
    async def get_status(link: LinkDep) -> dict[str, Any]:
        """Instruction, last twist and its decision source, brain latency and age, lidar minima, loop timing."""
        return status_to_dict(link.id, await link.get_status())

    @router.get("/brain/debug", response_model=BrainDebugOut, dependencies=read,
                responses={**responses.READ, 502: responses.REFUSED})
    async def get_brain_debug(link: LinkDep) -> dict[str, Any]:
        """What the brain thinks: the `debug` object of its latest successful answer this episode (a mapping
        brain's map, path, target, pose and mode), or null when there is none yet. At most 64 kB."""
        return brain_debug_to_dict(link.id, await link.get_brain_debug())

    @router.get("/status/stream", dependencies=read, response_class=StreamingResponse,
                responses={200: {"content": {"text/event-stream": {}}}})
    async def status_stream(link: LinkDep, scan: bool = True) -> StreamingResponse:
        """Server-Sent Events: `status` (as GET /status), `scan` (lidar + odometry, when the robot has a sim
        and scan=true) and `upstream` ({upstream, ok, detail}) when a cerebellum/sim goes down or comes back."""
        return StreamingResponse(status_events(link, scan, streams), media_type="text/event-stream",
                                 headers={"Cache-Control": "no-cache", "X-Accel-Buffering": "no"})

    @router.get("/spec", dependencies=read, responses={**responses.READ, 502: responses.REFUSED})
    async def get_spec(link: LinkDep) -> dict[str, Any]:
        """Which robot the sim serves (its GetRobotSpec): `kind` (`mobile_base` | `arm`), action and state names,
        cameras, scenarios. 404 for a robot without a sim address."""
        if link.obs_feed is None:
            raise HTTPException(404, f"robot {link.id!r} has no sim address configured, so no robot spec")
        return robot_spec_to_dict(link.id, await link.get_robot_spec())

    @router.get("/scan", dependencies=read, responses=responses.READ)
    async def get_scan(link: LinkDep) -> dict[str, Any]:
        """The latest lidar scan and odometry from the sim's observation stream."""
        return observation_to_dict(link.id, await latest_observation(link, obs_timeout_s))

    @router.get("/camera.jpg", dependencies=read, response_class=Response,
                responses={200: {"content": {"image/jpeg": {}}}, **responses.READ})
    async def camera_jpg(link: LinkDep, name: CameraName = None) -> Response:
        """The latest frame of one camera as JPEG (404 naming the cameras when the robot has no such one)."""
        frame = await latest_camera_frame(link, obs_timeout_s, name)
        return Response(frame.jpeg, media_type="image/jpeg", headers={"Cache-Control": "no-store"})

    @router.get("/camera.mjpeg", dependencies=read, response_class=StreamingResponse,
                responses={200: {"content": {"multipart/x-mixed-replace": {}}}, **responses.READ})
    async def camera_mjpeg(link: LinkDep, name: CameraName = None) -> StreamingResponse:
        """Live camera as MJPEG (multipart/x-mixed-replace), at most `stream_hz` frames a second."""
        # 404/503 now, not an empty stream
        await latest_camera_frame(link, obs_timeout_s, name)
        assert link.camera_feed is not None
        return StreamingResponse(mjpeg_frames(link.camera_feed, streams, name),
                                 media_type="multipart/x-mixed-replace; boundary=frame",
                                 headers={"Cache-Control": "no-store"})

    return router


def robots_listing(ctx: GatewayContext) -> dict[str, Any]:
    """GET /robots: the robots served, the default one, and the base geometry the page draws."""
    fp = MOBILE_BASE.footprint
    return {"default": ctx.default_id,
            "robots": [{"id": r.id, "cerebellum_addr": r.cerebellum_addr, "sim_addr": r.sim_addr or None,
                        "live_view": bool(r.sim_addr), "default": r.id == ctx.default_id}
                       for r in ctx.settings.robot_list()],
            "base": {"footprint": {"x_min": fp.x_min, "x_max": fp.x_max, "y_min": fp.y_min, "y_max": fp.y_max},
                     "hard_avoid_m": MOBILE_BASE.hard_avoid_m, "range_max": MOBILE_BASE.range_max}}


def alerts_router(ctx: GatewayContext, access: Access) -> APIRouter:
    """Alertmanager's webhook receiver and the firing alerts it leaves."""
    router = APIRouter(tags=["alerts"])

    @router.post("/alerts/webhook", response_model=WebhookAck,
                 dependencies=[Depends(access.require_alerts), Depends(size_limit(ctx.settings.max_body_bytes))],
                 openapi_extra=request_body_doc(AlertmanagerWebhook),
                 responses={401: responses.UNAUTHORIZED, 413: responses.TOO_LARGE, 400: responses.UNDECODABLE,
                            422: responses.INVALID})
    async def alerts_webhook(note: Annotated[AlertmanagerWebhook, Depends(json_model(AlertmanagerWebhook))]
                             ) -> WebhookAck:
        """Alertmanager's `webhook_config` target (payload version 4; `http_config.authorization` sends the
        webhook's credential: GATEWAY_ALERTS_TOKEN, else GATEWAY_ALERTS_TOKEN_FILE's, else GATEWAY_TOKEN;
        none configured = every call refused). Firing alerts are kept, resolved ones forgotten."""
        firing = ctx.alerts.apply(note)
        log.info("alertmanager: %s (%d alerts); %d firing", note.status, len(note.alerts), firing)
        return WebhookAck(firing=firing)

    @router.get("/alerts", response_model=AlertsOut, dependencies=[Depends(access.require_read)],
                responses={401: responses.UNAUTHORIZED, 422: responses.INVALID})
    async def get_alerts() -> AlertsOut:
        """The alerts firing now, as Alertmanager last told this gateway."""
        return AlertsOut(alerts=ctx.alerts.firing())

    return router


def ops_router(ctx: GatewayContext, access: Access) -> APIRouter:
    """Fleet listing, health, Prometheus metrics and the page."""
    router = APIRouter()
    settings, links = ctx.settings, ctx.links

    @router.get("/robots", dependencies=[Depends(access.require_read)], tags=["robots"],
                responses={401: responses.UNAUTHORIZED, 422: responses.INVALID})
    async def list_robots() -> dict[str, Any]:
        """The robots this gateway serves, which one the bare paths address, and the robot base's geometry."""
        return robots_listing(ctx)

    @router.get("/health", tags=["ops"], responses={422: responses.INVALID, 503: {
        "description": "strict=true and an upstream is down (same body as 200)"}})
    async def health(strict: bool = False) -> JSONResponse:
        """The gateway is up (200); `ready` says whether every cerebellum and sim answers its health check.
        With strict=true, 503 unless ready (for readiness probes that should follow the robot)."""
        results = await asyncio.gather(*(link.health() for link in links.values()))
        robots = dict(zip(links, results, strict=True))
        ready = all(r["cerebellum"]["ok"] and (r["sim"] is None or r["sim"]["ok"]) for r in robots.values())
        body = {"ok": True, "ready": ready, "version": VERSION, "default_robot": ctx.default_id, "robots": robots,
                "auth": bool(settings.token), "auth_reads": bool(settings.token and settings.token_reads)}
        return JSONResponse(body, status_code=503 if strict and not ready else 200)

    @router.get("/metrics", tags=["ops"], response_class=Response)
    async def prometheus_metrics() -> Response:
        return Response(generate_latest(ctx.metrics.registry), media_type=CONTENT_TYPE_LATEST)

    @router.get("/", include_in_schema=False)
    async def index() -> FileResponse:
        return FileResponse(STATIC_DIR / "index.html", headers={"Cache-Control": "no-cache"})

    return router
