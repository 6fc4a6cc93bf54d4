"""The gateway's FastAPI app: instructions in, status and a live view out.

Every robot route exists twice: `/robots/{robot_id}/...` for a fleet and the
bare path (`/instruction`, `/status`, ...) for the default (or only) robot.
"""

import asyncio
import contextlib
import json
import logging
import re
import time
import unicodedata
import uuid
from collections.abc import AsyncIterator, Callable
from pathlib import Path as FsPath
from typing import Annotated, Any

from fastapi import APIRouter, Depends, FastAPI, HTTPException, Path, Query, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import FileResponse, JSONResponse, Response, StreamingResponse
from fastapi.staticfiles import StaticFiles
from fastapi_offline import FastAPIOffline
from prometheus_client import CONTENT_TYPE_LATEST, generate_latest
from pydantic import BaseModel, Field, field_validator

from cerebra.gateway.convert import observation_to_dict, status_to_dict
from cerebra.gateway.metrics import GatewayMetrics
from cerebra.gateway.security import RateLimiter, retry_after_header, token_matches
from cerebra.gateway.settings import GatewaySettings
from cerebra.gateway.upstream import RobotLink, UpstreamError

log = logging.getLogger("cerebra.gateway")
STATIC_DIR = FsPath(__file__).parent / "static"
MAX_TEXT = 500
ID_RE = re.compile(r"^[A-Za-z0-9_.:-]{1,64}$")
VERSION = "0.1.0"


# ---------------------------------------------------------------- models
class InstructionIn(BaseModel):
    text: str = Field(description=f"what the robot should do; trimmed, 1-{MAX_TEXT} characters, one line",
                      examples=["go to the white cylinder"])
    id: str | None = Field(None, description="optional caller-chosen id (letters, digits, _ . : -); "
                                              "generated when absent")

    @field_validator("text")
    @classmethod
    def _check_text(cls, v: str) -> str:
        v = v.strip()
        if not v:
            raise ValueError("text is empty (after trimming whitespace); say what the robot should do")
        if len(v) > MAX_TEXT:
            raise ValueError(f"text is {len(v)} characters long; at most {MAX_TEXT} are allowed")
        bad = next((c for c in v if unicodedata.category(c) == "Cc"), None)
        if bad is not None:
            raise ValueError(f"text contains a control character (U+{ord(bad):04X}); send one line of plain text")
        return v

    @field_validator("id")
    @classmethod
    def _check_id(cls, v: str | None) -> str | None:
        if v is not None and not ID_RE.match(v):
            raise ValueError("id must be 1-64 letters, digits or _ . : -")
        return v


class InstructionAccepted(BaseModel):
    id: str
    text: str
    accepted_at: float = Field(description="unix time, seconds")
    robot: str


class Stopped(BaseModel):
    stopped: bool = True
    robot: str
    at: float = Field(description="unix time, seconds")


# ---------------------------------------------------------------- helpers
def _validation_message(errors: list[dict[str, Any]]) -> str:
    parts = []
    for e in errors:
        loc = ".".join(str(p) for p in e.get("loc", ()) if p != "body") or "body"
        msg = str(e.get("msg", "invalid")).removeprefix("Value error, ")
        if e.get("type") == "json_invalid":
            loc, msg = "body", "is not valid JSON; send {\"text\": \"...\"}"
        elif e.get("type") == "missing" and loc == "body":
            msg = "is missing; send {\"text\": \"...\"}"
        elif e.get("type") == "model_attributes_type" and loc == "body":
            msg = "must be a JSON object like {\"text\": \"...\"} (Content-Type: application/json)"
        parts.append(f"{loc}: {msg}")
    return "; ".join(parts)


def _sse(event: str, data: Any) -> bytes:
    return f"event: {event}\ndata: {json.dumps(data, separators=(',', ':'))}\n\n".encode()


class MetricsMiddleware:
    """Counts every HTTP request by route template and status code (pure ASGI: streams pass through)."""

    def __init__(self, app: Any, metrics: GatewayMetrics) -> None:
        self.app, self.metrics = app, metrics

    async def __call__(self, scope: dict, receive: Callable, send: Callable) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        start = time.monotonic()
        code = 500

        async def _send(msg: dict) -> None:
            nonlocal code
            if msg["type"] == "http.response.start":
                code = msg["status"]
            await send(msg)

        try:
            await self.app(scope, receive, _send)
        finally:
            route = getattr(scope.get("route"), "path", None)
            if route is not None and scope.get("path", "").startswith("/robots/") and not route.startswith("/robots"):
                route = "/robots/{robot_id}" + route  # routes of an included router carry no prefix
            if route is None:
                route = "/static" if scope.get("path", "").startswith("/static/") else "unmatched"
            self.metrics.requests.labels(scope["method"], route, str(code)).inc()
            if "stream" not in route and "mjpeg" not in route:
                self.metrics.request_seconds.labels(route).observe(time.monotonic() - start)


# ---------------------------------------------------------------- app
def create_app(settings: GatewaySettings) -> FastAPI:
    metrics = GatewayMetrics()
    links = {spec.id: RobotLink(spec, metrics, settings.upstream_timeout_s, settings.stream_hz)
             for spec in settings.robot_list()}
    default_id = settings.default_robot_id()
    limiter = RateLimiter(settings.rate_limit_per_min, settings.rate_limit_burst)
    min_interval = 1.0 / settings.stream_hz

    closing = asyncio.Event()

    def begin_shutdown() -> None:
        """End every open stream now, so a SIGTERM with browsers attached exits at once."""
        closing.set()
        for link in links.values():
            for feed in (link.status_feed, link.obs_feed):
                if feed is not None:
                    feed.wake()

    @contextlib.asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        app.state.loop = asyncio.get_running_loop()
        for link in links.values():
            link.open()
        log.info("robots: %s (default %s)", ", ".join(
            f"{r.id}=cerebellum {r.cerebellum_addr}" + (f", sim {r.sim_addr}" if r.sim_addr else "")
            for r in settings.robot_list()), default_id)
        yield
        await asyncio.gather(*(link.close() for link in links.values()), return_exceptions=True)

    app = FastAPIOffline(title="cerebra gateway", version=VERSION, lifespan=lifespan,
                  description="Instructions in, status and a live view out. Robot routes exist as "
                              "`/robots/{robot_id}/...` and, for the default robot, without the prefix.")
    app.state.settings, app.state.links, app.state.metrics = settings, links, metrics
    app.state.begin_shutdown = begin_shutdown
    app.add_middleware(MetricsMiddleware, metrics=metrics)

    # --- errors ---
    @app.exception_handler(RequestValidationError)
    async def _on_validation(_: Request, exc: RequestValidationError) -> JSONResponse:
        errors = [{k: v for k, v in e.items() if k in ("loc", "msg", "type")} for e in exc.errors()]
        return JSONResponse(status_code=422, content={"detail": _validation_message(errors), "errors": errors})

    @app.exception_handler(UpstreamError)
    async def _on_upstream(_: Request, exc: UpstreamError) -> JSONResponse:
        code = 503 if exc.down else 422 if exc.code.name == "INVALID_ARGUMENT" else 502
        log.warning("%s", exc.message)
        return JSONResponse(status_code=code, content={"detail": exc.message, "upstream": exc.upstream,
                                                       "robot": exc.robot, "grpc_code": exc.code.name})

    # --- auth ---
    def _check(request: Request, query_token: str | None = None) -> None:
        if not settings.token:
            return
        if not token_matches(settings.token, request.headers.get("authorization"), query_token):
            metrics.auth_failures.inc()
            raise HTTPException(401, "missing or wrong bearer token (send 'Authorization: Bearer <GATEWAY_TOKEN>')",
                                headers={"WWW-Authenticate": "Bearer"})

    def require_write(request: Request) -> None:
        _check(request)

    def require_read(request: Request,
                     token: Annotated[str | None, Query(description="token for reads when headers cannot be "
                                                                    "sent (EventSource, <img>)")] = None) -> None:
        if settings.token_reads:
            _check(request, token)

    def rate_limit(request: Request) -> None:
        key = request.client.host if request.client else "?"
        wait = limiter.acquire(key)
        if wait > 0:
            metrics.rate_limited.inc()
            raise HTTPException(429, f"too many instructions: at most {settings.rate_limit_per_min:g} a minute "
                                     f"(burst {settings.rate_limit_burst}); retry in {wait:.1f} s",
                                headers={"Retry-After": retry_after_header(wait)})

    # --- robot resolution ---
    def default_link() -> RobotLink:
        return links[default_id]

    def path_link(robot_id: Annotated[str, Path(description="robot id (see GET /robots)")]) -> RobotLink:
        link = links.get(robot_id)
        if link is None:
            raise HTTPException(404, f"unknown robot {robot_id!r}; known robots: {sorted(links)}")
        return link

    def robot_router(get_link: Callable[..., RobotLink]) -> APIRouter:
        router = APIRouter()
        LinkDep = Annotated[RobotLink, Depends(get_link)]  # noqa: N806

        @router.post("/instruction", status_code=202, response_model=InstructionAccepted,
                     dependencies=[Depends(require_write), Depends(rate_limit)],
                     responses={401: {}, 422: {}, 429: {}, 503: {"description": "cerebellum unreachable"}})
        async def post_instruction(body: InstructionIn, link: LinkDep) -> InstructionAccepted:
            """Set the instruction; the cerebellum drops any cached brain action at once."""
            try:
                ack = await link.set_instruction(body.text, body.id or uuid.uuid4().hex[:12])
            except UpstreamError:
                metrics.instructions.labels(link.id, "upstream_error").inc()
                raise
            metrics.instructions.labels(link.id, "accepted").inc()
            log.info("robot %s: instruction %s %r", link.id, ack.id, ack.text)
            return InstructionAccepted(id=ack.id, text=ack.text, accepted_at=ack.accepted_at or time.time(),
                                       robot=link.id)

        @router.post("/stop", response_model=Stopped, dependencies=[Depends(require_write)],
                     responses={401: {}, 503: {"description": "cerebellum unreachable"}})
        async def post_stop(link: LinkDep) -> Stopped:
            """Clear the instruction: the robot stops on the next control tick. Never rate-limited."""
            try:
                ack = await link.stop()
            except UpstreamError:
                metrics.stops.labels(link.id, "upstream_error").inc()
                raise
            metrics.stops.labels(link.id, "ok").inc()
            log.info("robot %s: stop", link.id)
            return Stopped(robot=link.id, at=ack.accepted_at or time.time())

        @router.get("/status", dependencies=[Depends(require_read)],
                    responses={503: {"description": "cerebellum unreachable"}})
        async def get_status(link: LinkDep) -> dict[str, Any]:
            """Instruction, last twist and its decision source, brain latency and age, lidar minima, loop timing."""
            return status_to_dict(link.id, await link.get_status())

        @router.get("/status/stream", dependencies=[Depends(require_read)], response_class=StreamingResponse,
                    responses={200: {"content": {"text/event-stream": {}}}})
        async def status_stream(link: LinkDep, scan: bool = True) -> StreamingResponse:
            """Server-Sent Events: `status` (as GET /status), `scan` (lidar + odometry, when the robot has a sim
            and scan=true) and `upstream` ({upstream, ok, detail}) when a cerebellum/sim goes down or comes back."""
            return StreamingResponse(_status_events(link, scan and link.obs_feed is not None),
                                     media_type="text/event-stream",
                                     headers={"Cache-Control": "no-cache", "X-Accel-Buffering": "no"})

        @router.get("/scan", dependencies=[Depends(require_read)])
        async def get_scan(link: LinkDep) -> dict[str, Any]:
            """The latest lidar scan and odometry from the sim's observation stream."""
            obs = await _latest_observation(link)
            return observation_to_dict(link.id, obs)

        @router.get("/camera.jpg", dependencies=[Depends(require_read)], response_class=Response,
                    responses={200: {"content": {"image/jpeg": {}}}})
        async def camera_jpg(link: LinkDep) -> Response:
            """The latest camera frame as JPEG."""
            obs = await _latest_observation(link)
            return Response(obs.frame.jpeg, media_type="image/jpeg", headers={"Cache-Control": "no-store"})

        @router.get("/camera.mjpeg", dependencies=[Depends(require_read)], response_class=StreamingResponse,
                    responses={200: {"content": {"multipart/x-mixed-replace": {}}}})
        async def camera_mjpeg(link: LinkDep) -> StreamingResponse:
            """Live camera as MJPEG (multipart/x-mixed-replace), at most `stream_hz` frames a second."""
            await _latest_observation(link)  # 404/503 now rather than an empty stream
            return StreamingResponse(_mjpeg(link), media_type="multipart/x-mixed-replace; boundary=frame",
                                     headers={"Cache-Control": "no-store"})

        return router

    async def _latest_observation(link: RobotLink) -> Any:
        feed = link.obs_feed
        if feed is None:
            raise HTTPException(404, f"robot {link.id!r} has no sim address configured, so no live view")
        obs = await feed.wait_fresh(max(2.0, 2 * settings.upstream_timeout_s),
                                    newer_than=time.monotonic() - 5.0)
        if obs is None and feed.error is None:
            obs = feed.value  # stream healthy but quiet: a lockstep sim publishes only while it is stepped
        if obs is None:
            detail = feed.error or f"no observation from the sim of robot {link.id!r} at {link.spec.sim_addr} yet"
            raise HTTPException(503, detail)
        return obs

    async def _mjpeg(link: RobotLink) -> AsyncIterator[bytes]:
        assert link.obs_feed is not None
        metrics.stream_clients.labels("camera").inc()
        try:
            async with link.obs_feed.subscribe() as ev:
                seen = -1
                ev.set()
                while True:
                    await ev.wait()
                    ev.clear()
                    if closing.is_set():
                        return
                    obs = link.obs_feed.value
                    if obs is not None and link.obs_feed.version != seen and obs.frame.jpeg:
                        seen = link.obs_feed.version
                        jpeg = obs.frame.jpeg
                        yield (b"--frame\r\nContent-Type: image/jpeg\r\nContent-Length: "
                               + str(len(jpeg)).encode() + b"\r\n\r\n" + jpeg + b"\r\n")
                        await asyncio.sleep(min_interval)
        finally:
            metrics.stream_clients.labels("camera").dec()

    async def _status_events(link: RobotLink, want_scan: bool) -> AsyncIterator[bytes]:
        metrics.stream_clients.labels("status").inc()
        feeds = [("cerebellum", link.status_feed)] + ([("sim", link.obs_feed)] if want_scan and link.obs_feed else [])
        ev = asyncio.Event()
        seen = {name: -1 for name, _ in feeds}
        up: dict[str, bool | None] = {name: None for name, _ in feeds}
        try:
            async with contextlib.AsyncExitStack() as stack:
                for _, feed in feeds:
                    await stack.enter_async_context(feed.subscribe(ev))
                yield b"retry: 2000\n\n"
                ev.set()
                while True:
                    try:
                        await asyncio.wait_for(ev.wait(), 15.0)
                    except TimeoutError:
                        yield b": keep-alive\n\n"
                        continue
                    ev.clear()
                    if closing.is_set():
                        return
                    for name, feed in feeds:
                        if feed.version == seen[name] or feed.version == 0:
                            continue
                        seen[name] = feed.version
                        ok = feed.error is None
                        if ok != up[name]:
                            up[name] = ok
                            yield _sse("upstream", {"robot": link.id, "upstream": name, "ok": ok,
                                                    "detail": feed.error})
                        if ok and feed.value is not None:
                            if name == "cerebellum":
                                yield _sse("status", status_to_dict(link.id, feed.value))
                            else:
                                yield _sse("scan", observation_to_dict(link.id, feed.value))
                    await asyncio.sleep(min_interval)
        finally:
            metrics.stream_clients.labels("status").dec()

    app.include_router(robot_router(default_link), tags=["default robot"])
    app.include_router(robot_router(path_link), prefix="/robots/{robot_id}", tags=["robots"])

    # --- fleet, health, metrics, page ---
    @app.get("/robots", dependencies=[Depends(require_read)], tags=["robots"])
    async def list_robots() -> dict[str, Any]:
        """The robots this gateway serves, and which one the bare paths address."""
        return {"default": default_id, "robots": [
            {"id": r.id, "cerebellum_addr": r.cerebellum_addr, "sim_addr": r.sim_addr or None,
             "live_view": bool(r.sim_addr), "default": r.id == default_id} for r in settings.robot_list()]}

    @app.get("/health", tags=["ops"])
    async def health(strict: bool = False) -> JSONResponse:
        """The gateway is up (200); `ready` says whether every cerebellum and sim answers its health check.
        With strict=true, 503 unless ready (for readiness probes that should follow the robot)."""
        results = await asyncio.gather(*(link.health() for link in links.values()))
        robots = dict(zip(links, results, strict=True))
        ready = all(r["cerebellum"]["ok"] and (r["sim"] is None or r["sim"]["ok"]) for r in robots.values())
        body = {"ok": True, "ready": ready, "version": VERSION, "default_robot": default_id, "robots": robots,
                "auth": bool(settings.token), "auth_reads": bool(settings.token and settings.token_reads)}
        return JSONResponse(body, status_code=503 if strict and not ready else 200)

    @app.get("/metrics", tags=["ops"], response_class=Response)
    async def prometheus_metrics() -> Response:
        return Response(generate_latest(metrics.registry), media_type=CONTENT_TYPE_LATEST)

    @app.get("/", include_in_schema=False)
    async def index() -> FileResponse:
        return FileResponse(STATIC_DIR / "index.html", headers={"Cache-Control": "no-cache"})

    app.mount("/static", StaticFiles(directory=STATIC_DIR), name="static")
    return app
