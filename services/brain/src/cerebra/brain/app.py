"""/act, /health and /metrics: a thin ASGI adapter over one Policy.

POST /act is one handler on an ASGI fast path (no routing, no Request objects): admission is
decided from the request line alone, before the body is read or decoded, so a refusal (503 with
Retry-After while loading or when every slot is taken) costs a few microseconds. Admitted
requests read their body (bounded in size and time), validate it on the event loop, and run
base64, the image header check, decoding and inference on worker threads, so /health answers at
once while /act is saturated. A model backend gets one worker thread and a bounded queue.
Everything else (health, metrics, reset, API docs) goes through FastAPI; the OpenAPI operation of
/act is generated from the same models the handler validates with (cerebra.brain.schemas).
"""

from __future__ import annotations

import asyncio
import json
import logging
import math
import os
import time
from concurrent.futures import ThreadPoolExecutor
from typing import Any

from fastapi import FastAPI
from fastapi.openapi.utils import get_openapi
from fastapi.responses import JSONResponse, Response
from fastapi_offline import FastAPIOffline
from pydantic import ValidationError

from cerebra.brain import arm, imaging
from cerebra.brain.metrics import BrainMetrics
from cerebra.brain.pacing import HealthCache, RefusalPacer
from cerebra.brain.policy import BrainError, ImageError, Inference, ModelOutputError, Observation, Policy
from cerebra.brain.schemas import ActRequest, ArmActRequest, act_operation
from cerebra.brain.settings import BrainSettings
from cerebra.common.arm import ARM

log = logging.getLogger("cerebra.brain.app")
_JSON = "application/json"
Reply = tuple[int, bytes, dict[str, str]]


def _pick_scale(width: int, want: int) -> int:
    for s in (8, 4, 2):
        if width // s >= want:
            return s
    return 1


def _json(status: int, payload: Any, headers: dict[str, str] | None = None) -> Reply:
    return status, json.dumps(payload).encode(), headers or {}


def retry_after(seconds: float) -> dict[str, str]:
    """A Retry-After header: whole seconds, at least 1."""
    return {"Retry-After": str(max(1, math.ceil(seconds)) if math.isfinite(seconds) else 1)}


class BrainRuntime:
    """The policy plus everything /act needs around it: readiness, workers, admission, metrics."""

    def __init__(self, settings: BrainSettings, policy: Policy, workers: int = 1) -> None:
        self.settings = settings
        self.policy = policy
        self.workers = workers   # server processes on the port (this is one of them)
        self.metrics = BrainMetrics(policy.backend, policy.model, policy.device)
        self.metrics.known_state_keys(list(getattr(policy, "state_default_keys", [])))
        threads = settings.rule_threads if policy.concurrent else 1
        self.executor = ThreadPoolExecutor(max_workers=threads, thread_name_prefix=f"brain-{policy.backend}")
        self.capacity = threads + settings.queue_size
        self.inflight = 0        # admitted /act requests; touched only on the event loop
        self.ready = False
        self.error: str | None = None
        self.load_s: float | None = None
        self.health = HealthCache(policy.health)
        self.robots: tuple[str, ...] = tuple(getattr(policy, "robots", (arm.MOBILE,)))

    def load(self) -> None:
        """Load the backend (weights); record the time; never raises (the error is kept for /health)."""
        t0 = time.monotonic()
        try:
            self.policy.load()
        except Exception as err:
            self.error = f"{type(err).__name__}: {err}"
            log.error("backend %s failed to load: %s", self.policy.backend, self.error)
            return
        self.load_s = time.monotonic() - t0
        self.metrics.set_info(self.policy.backend, self.policy.model, self.policy.device)  # device known now
        self.metrics.model_load.labels(self.policy.backend).set(self.load_s)
        self.metrics.ready.labels(self.policy.backend).set(1)
        self.ready = True
        backend = self.policy.health()
        if backend.get("ready", True) is False:   # loaded, but its upstream cannot serve (yet)
            why = backend.get("upstream_error") or ("the upstream is unreachable" if backend.get("upstream_up") is False
                                                    else "start-up checks of the upstream are pending")
            log.warning("backend %s loaded (model %s) in %.2fs but NOT ready: %s", self.policy.backend,
                        self.policy.model, self.load_s, why)
            return
        log.info("backend %s ready (model %s, device %s) in %.2fs", self.policy.backend, self.policy.model,
                 self.policy.device, self.load_s)

    def run(self, req: ActRequest | ArmActRequest) -> tuple[Inference, float]:
        """Worker-thread half of /act: image checks, decode, inference. Returns (inference, seconds)."""
        t0 = time.perf_counter()
        if isinstance(req, ArmActRequest):
            try:
                arm_obs = arm.observation(req, list(getattr(self.policy, "camera_needs", [])), self.settings.max_pixels)
            except ImageError as err:
                return imaging.unusable_image(err, arm=True), time.perf_counter() - t0
            result = self.policy.infer(arm_obs)
            if not result.vectors:
                raise ModelOutputError("backend returned no arm action", result.raw)
            return result, time.perf_counter() - t0
        raw = imaging.b64_to_bytes(req.image_b64)
        obs = Observation(instruction=req.instruction, jpeg=raw, image_b64=req.image_b64,
                          sensor_context=req.sensor_context, timestamp=req.timestamp)
        want = self.policy.decode_width
        try:
            width, _ = imaging.check_image(raw, self.settings.max_pixels)
            obs.image_bgr = imaging.decode(raw, 1 if want == 0 else _pick_scale(width, want))
        except ImageError as err:
            return imaging.unusable_image(err, arm=False), time.perf_counter() - t0
        result = self.policy.infer(obs)
        if not result.actions:
            raise ModelOutputError("backend returned no action", result.raw)
        return result, time.perf_counter() - t0

    def health_info(self) -> dict[str, Any]:
        """/health's body; `ready` follows the backend's own health() (an upstream that is down)."""
        info: dict[str, Any] = {"ok": self.error is None, "backend": self.policy.backend, "model": self.policy.model,
                                "device": self.policy.device, "queue_depth": self.inflight,
                                "queue_capacity": self.capacity, "load_s": self.load_s, "workers": self.workers,
                                "pid": os.getpid(), "robots": list(self.robots)}
        if self.error:
            info["error"] = self.error
        backend = self.health.get()
        info.update(backend)
        info["ready"] = self.ready and backend.get("ready", True) is not False
        self.metrics.ready.labels(self.policy.backend).set(1 if info["ready"] else 0)
        return info


class ActHandler:
    """POST /act: admission from the request line, then body bytes -> (status, JSON bytes, headers)."""

    def __init__(self, rt: BrainRuntime) -> None:
        self.rt = rt
        self.m = rt.metrics
        cap = rt.capacity
        self._overloaded = _json(503, {"detail": f"overloaded: {cap} requests already queued"}, retry_after(1))
        self._loading = _json(503, {"detail": "backend is loading"}, retry_after(2))
        self._failed = _json(503, {"detail": "backend failed to load"}, retry_after(2))

    def admit(self) -> Reply | None:
        """Take a slot, or the refusal to send (nothing has been read: a refusal costs microseconds)."""
        rt = self.rt
        if not rt.ready:
            return self._failed if rt.error else self._loading
        if rt.inflight >= rt.capacity:
            self.m.rejected_b.inc()
            return self._overloaded
        rt.inflight += 1
        return None

    def release(self) -> None:
        self.rt.inflight -= 1

    def observe(self, status: int, t0: float) -> None:
        self.m.count(status)
        self.m.latency_b.observe(time.perf_counter() - t0)

    async def handle(self, body: bytes, t0: float) -> Reply:
        """An admitted request's body to its answer."""
        rt, m = self.rt, self.m
        shape = arm.request_shape(arm.peek(body) if len(rt.robots) > 1 else None, rt.robots)
        model: type[ActRequest] | type[ArmActRequest] = ActRequest if shape == arm.MOBILE else ArmActRequest
        try:
            req = model.model_validate_json(body)
        except ValidationError as err:
            detail = [{"loc": ["body", *e["loc"]], "msg": e["msg"], "type": e["type"]}
                      for e in err.errors(include_url=False, include_input=False)]
            return _json(422, {"detail": detail})
        m.queue_b.inc()
        try:
            result, infer_s = await asyncio.get_running_loop().run_in_executor(rt.executor, rt.run, req)
        except ModelOutputError as err:
            m.parse_failures.labels(rt.policy.backend).inc()
            raw = err.raw[:2000]   # empty for the VLM backends: their text goes to the log, not to callers
            return _json(502, {"detail": f"{err.detail}; raw output: {raw}" if raw else err.detail, "raw": raw})
        except BrainError as err:
            wait = getattr(err, "retry_after_s", None)
            return _json(err.status, {"detail": err.detail}, retry_after(float(wait)) if wait is not None else None)
        except Exception:
            log.exception("backend %s failed", rt.policy.backend)
            return _json(502, {"detail": f"backend {rt.policy.backend} failed"})
        finally:
            m.queue_b.dec()
        m.inference_b.observe(infer_s)
        return _json(200, self.answer(result, t0))

    def answer(self, result: Inference, t0: float) -> dict[str, Any]:
        if result.vectors:
            arm: dict[str, Any] = {
                "action": result.vectors[0].as_dict(), "actions": [v.as_dict() for v in result.vectors],
                "action_dt_s": result.action_dt_s or ARM.control_period_s,
                "model": result.model or self.rt.policy.model, "raw": result.raw}
            if getattr(self.rt.policy, "looks_at_images", True) is False:
                arm["images_used"] = False   # the answer did not depend on the pixels (frames on demand)
            if "image_error" in result.extra:
                arm["image_error"] = result.extra["image_error"]
            arm["latency_ms"] = round((time.perf_counter() - t0) * 1000.0, 3)
            return arm
        out: dict[str, Any] = {"action": result.action.as_dict(), "model": result.model or self.rt.policy.model,
                               "raw": result.raw}
        if len(result.actions) > 1 or result.action_dt_s is not None:
            out["actions"] = [a.as_dict() for a in result.actions]
            out["action_dt_s"] = result.action_dt_s
        if result.done is not None:
            out["done"] = {"reason": result.done}   # optional: the task is done (docs/CONTRACTS.md, tasks)
        if result.progress:
            out["progress"] = result.progress
        if "image_error" in result.extra:
            out["image_error"] = result.extra["image_error"]
        debug = result.extra.get("debug")
        if isinstance(debug, dict):
            out["debug"] = debug   # optional: what a mapping brain thinks (map, path, target; docs/CONTRACTS.md)
        defaults = result.extra.get("state_defaults")
        if defaults:
            out["state_defaults"] = list(defaults)
            for key in defaults:
                self.m.state_defaults.labels(self.rt.policy.backend, key).inc()
        out["latency_ms"] = round((time.perf_counter() - t0) * 1000.0, 3)
        return out


class BodyTooLargeError(Exception):
    """The request body is over BRAIN_MAX_BODY_BYTES (413)."""


class BrainApp:
    """The ASGI app: /act straight to ActHandler, everything else through FastAPI."""

    def __init__(self, rt: BrainRuntime) -> None:
        self.rt = rt
        self.handler = ActHandler(rt)
        self.limit = rt.settings.max_body_bytes
        self.body_timeout_s = rt.settings.body_timeout_s
        self.pacer = RefusalPacer(rt.settings.refusal_rate)
        self.m = rt.metrics
        self.fastapi = _fastapi(rt)

    async def __call__(self, scope: dict[str, Any], receive: Any, send: Any) -> None:
        if scope["type"] != "http" or scope["path"] != "/act":
            await self.fastapi(scope, receive, send)
            return
        if scope["method"] != "POST":
            self.m.count(405)
            await _send(send, _json(405, {"detail": "Method Not Allowed"}, {"Allow": "POST"}))
            return
        t0 = time.perf_counter()
        refusal = self.handler.admit()
        if refusal is not None:
            wait = self.pacer.delay(time.monotonic())
            if wait > 0.0:
                await asyncio.sleep(wait)
            self.m.count(refusal[0])   # counted, not timed: the latency histogram describes admitted requests
            await _send(send, refusal)
            return
        try:
            reply = await self._serve(scope, receive, t0)
        finally:
            self.handler.release()
        self.handler.observe(reply[0], t0)
        if reply[0] != CLIENT_GONE:   # nobody left to answer
            await _send(send, reply)

    async def _serve(self, scope: dict[str, Any], receive: Any, t0: float) -> Reply:
        try:
            async with asyncio.timeout(self.body_timeout_s):
                body = await self._read_body(scope, receive)
        except BodyTooLargeError:
            return _json(413, {"detail": f"request body over the limit of {self.limit} bytes"})
        except ClientGoneError:   # counted as status 499 (a client disconnect), no answer, nothing logged
            return _json(CLIENT_GONE, {"detail": "the client disconnected before its body arrived"})
        except TimeoutError:
            return _json(408, {"detail": f"request body did not arrive within {self.body_timeout_s:g} s"},
                         {"Connection": "close"})
        return await self.handler.handle(body, t0)

    async def _read_body(self, scope: dict[str, Any], receive: Any) -> bytes:
        """The body; BodyTooLargeError when over the limit (from Content-Length, then while streaming)."""
        for name, value in scope["headers"]:
            if name == b"content-length":
                if value.isdigit() and int(value) > self.limit:
                    raise BodyTooLargeError
                break
        chunks: list[bytes] = []
        size = 0
        while True:
            message = await receive()
            if message["type"] == "http.disconnect":
                raise ClientGoneError
            if message["type"] != "http.request":
                return b""
            chunk = message.get("body", b"")
            size += len(chunk)
            if size > self.limit:
                raise BodyTooLargeError
            chunks.append(chunk)
            if not message.get("more_body", False):
                return chunks[0] if len(chunks) == 1 else b"".join(chunks)


_JSON_HEADER = (b"content-type", _JSON.encode())


CLIENT_GONE = 499   # nginx's "client closed request": counted in requests_total{status="499"}, never sent


class ClientGoneError(Exception):
    """The client disconnected before its whole body arrived."""


async def _send(send: Any, reply: Reply) -> None:
    status, payload, headers = reply
    raw = [_JSON_HEADER, (b"content-length", str(len(payload)).encode())]
    raw += [(k.lower().encode(), v.encode()) for k, v in headers.items()]
    await send({"type": "http.response.start", "status": status, "headers": raw})
    await send({"type": "http.response.body", "body": payload})


def create_app(rt: BrainRuntime) -> BrainApp:
    return BrainApp(rt)


def _fastapi(rt: BrainRuntime) -> FastAPI:
    policy, m = rt.policy, rt.metrics
    app = FastAPIOffline(title="cerebra brain", version="0.1.0",
                         description="One camera image + an instruction -> a velocity command "
                                     "(docs/CONTRACTS.md, Brain HTTP API).")
    app.state.runtime = rt
    not_ready: dict[int | str, dict[str, Any]] = {
        503: {"description": "the backend is not ready", "content": {_JSON: {"schema": {"type": "object"}}}}}

    @app.get("/health", responses=not_ready)
    async def health() -> JSONResponse:
        """The backend, its readiness (200 ready, 503 not), queue depth and the backend's own fields."""
        info = rt.health_info()
        return JSONResponse(info, status_code=200 if info["ready"] else 503)

    @app.post("/reset", responses=not_ready)
    async def reset() -> JSONResponse:
        """Clear the backend's per-episode state (LeRobot action queues, the adversary's RNG)."""
        if not rt.ready:
            return JSONResponse({"detail": "backend is not ready"}, status_code=503)
        await asyncio.get_running_loop().run_in_executor(rt.executor, policy.reset)
        return JSONResponse({"ok": True})

    @app.get("/metrics", response_class=Response, responses={200: {
        "description": "Prometheus text exposition format", "content": {"text/plain": {"schema": {"type": "string"}}}}})
    async def metrics() -> Response:
        """Prometheus metrics (summed over every worker process)."""
        rt.health_info()   # the readiness gauge follows the backend's health (cached, one probe a second)
        return Response(m.exposition(), media_type="text/plain; version=0.0.4; charset=utf-8")

    def openapi() -> dict[str, Any]:
        if app.openapi_schema is None:
            schema = get_openapi(title=app.title, version=app.version, description=app.description,
                                 routes=app.routes)
            schema["paths"]["/act"] = act_operation(schema.setdefault("components", {}).setdefault("schemas", {}),
                                                    rt.robots)
            app.openapi_schema = schema
        return app.openapi_schema

    app.openapi = openapi  # type: ignore[method-assign]
    return app
