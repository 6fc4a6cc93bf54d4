"""/act, /health and /metrics: a thin FastAPI adapter over one Policy.

The event loop only parses HTTP and validates JSON; base64, the image header
check, decoding and inference run on worker threads, so /health answers at once
while /act is saturated. A model backend gets one worker (one inference at a
time) and a bounded queue; beyond it /act answers 503 with Retry-After.
"""

from __future__ import annotations

import asyncio
import json
import logging
import os
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from typing import Any

from fastapi import FastAPI, Request
from fastapi.responses import JSONResponse, Response
from fastapi_offline import FastAPIOffline
from prometheus_client import CONTENT_TYPE_LATEST
from pydantic import ValidationError

from cerebra.brain import imaging
from cerebra.brain.metrics import BrainMetrics
from cerebra.brain.policy import BrainError, Inference, ModelOutputError, Observation, Policy
from cerebra.brain.schemas import ActRequest, ActResponse
from cerebra.brain.settings import BrainSettings

log = logging.getLogger("cerebra.brain.app")
_JSON = "application/json"
_JSON_B = _JSON.encode()


def _pick_scale(width: int, want: int) -> int:
    for s in (8, 4, 2):
        if width // s >= want:
            return s
    return 1


class BrainRuntime:
    """The policy plus everything /act needs around it: readiness, workers, admission, metrics."""

    def __init__(self, settings: BrainSettings, policy: Policy, workers: int = 1) -> None:
        self.settings = settings
        self.policy = policy
        self.workers = workers   # server processes on the port (this is one of them)
        self.metrics = BrainMetrics(policy.backend, policy.model, policy.device)
        threads = settings.rule_threads if policy.concurrent else 1
        self.executor = ThreadPoolExecutor(max_workers=threads, thread_name_prefix=f"brain-{policy.backend}")
        self.capacity = threads + settings.queue_size
        self.inflight = 0
        self.ready = False
        self.error: str | None = None
        self.load_s: float | None = None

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
        log.info("backend %s ready (model %s, device %s) in %.2fs", self.policy.backend, self.policy.model,
                 self.policy.device, self.load_s)

    def run(self, req: ActRequest) -> tuple[Inference, float]:
        """Worker-thread half of /act: image checks, decode, inference. Returns (inference, seconds)."""
        t0 = time.perf_counter()
        raw = imaging.b64_to_bytes(req.image_b64)
        width, _ = imaging.check_image(raw, self.settings.max_pixels)
        obs = Observation(instruction=req.instruction, jpeg=raw, image_b64=req.image_b64,
                          sensor_context=req.sensor_context, timestamp=req.timestamp)
        want = self.policy.decode_width
        obs.image_bgr = imaging.decode(raw, 1 if want == 0 else _pick_scale(width, want))
        result = self.policy.infer(obs)
        if not result.actions:
            raise ModelOutputError("backend returned no action", result.raw)
        return result, time.perf_counter() - t0


def _json(status: int, payload: Any, headers: dict[str, str] | None = None) -> tuple[int, bytes, dict[str, str]]:
    return status, json.dumps(payload).encode(), headers or {}


class ActHandler:
    """POST /act from body bytes to (status, JSON bytes, extra headers); shared by both entry points."""

    def __init__(self, rt: BrainRuntime) -> None:
        self.rt = rt
        self.m = rt.metrics
        self.lock = threading.Lock()

    async def handle(self, body: bytes | None, t0: float) -> tuple[int, bytes, dict[str, str]]:
        status, payload, headers = await self._handle(body, t0)
        self.m.count(status)
        self.m.latency_b.observe(time.perf_counter() - t0)
        return status, payload, headers

    async def _handle(self, body: bytes | None, t0: float) -> tuple[int, bytes, dict[str, str]]:
        rt, m = self.rt, self.m
        if body is None:
            return _json(413, {"detail": f"request body over the limit of {rt.settings.max_body_bytes} bytes"})
        try:
            req = ActRequest.model_validate_json(body)
        except ValidationError as err:
            detail = [{"loc": ["body", *e["loc"]], "msg": e["msg"], "type": e["type"]}
                      for e in err.errors(include_url=False, include_input=False)]
            return _json(422, {"detail": detail})
        if not req.instruction.strip():
            return _json(400, {"detail": "instruction is empty"})
        if not rt.ready:
            why = "backend failed to load" if rt.error else "backend is loading"
            return _json(503, {"detail": why}, {"Retry-After": "2"})
        with self.lock:
            full = rt.inflight >= rt.capacity
            if not full:
                rt.inflight += 1
        if full:
            m.rejected.labels(rt.policy.backend).inc()
            return _json(503, {"detail": f"overloaded: {rt.capacity} requests already queued"}, {"Retry-After": "1"})
        m.queue_b.inc()
        try:
            result, infer_s = await asyncio.get_running_loop().run_in_executor(rt.executor, rt.run, req)
        except ModelOutputError as err:
            m.parse_failures.labels(rt.policy.backend).inc()
            return _json(502, {"detail": f"{err.detail}; raw output: {err.raw[:2000]}", "raw": err.raw[:2000]})
        except BrainError as err:
            return _json(err.status, {"detail": err.detail})
        except Exception:
            log.exception("backend %s failed", rt.policy.backend)
            return _json(502, {"detail": f"backend {rt.policy.backend} failed"})
        finally:
            m.queue_b.dec()
            with self.lock:
                rt.inflight -= 1
        m.inference_b.observe(infer_s)
        out: dict[str, Any] = {"action": result.action.as_dict(), "model": result.model or rt.policy.model,
                               "raw": result.raw}
        if len(result.actions) > 1 or result.action_dt_s is not None:
            out["actions"] = [a.as_dict() for a in result.actions]
            out["action_dt_s"] = result.action_dt_s
        out["latency_ms"] = round((time.perf_counter() - t0) * 1000.0, 3)
        return _json(200, out)


class BrainApp:
    """The ASGI app: POST /act straight to ActHandler (no routing or Request objects on the hot path),
    everything else (health, metrics, reset, OpenAPI docs) through FastAPI."""

    def __init__(self, rt: BrainRuntime) -> None:
        self.rt = rt
        self.handler = ActHandler(rt)
        self.limit = rt.settings.max_body_bytes
        self.fastapi = _fastapi(rt, self.handler)

    async def __call__(self, scope: dict, receive: Any, send: Any) -> None:
        if scope["type"] != "http" or scope["path"] != "/act" or scope["method"] != "POST":
            await self.fastapi(scope, receive, send)
            return
        t0 = time.perf_counter()
        body = await self._read_body(scope, receive)
        status, payload, headers = await self.handler.handle(body, t0)
        raw_headers = [(b"content-type", _JSON_B), (b"content-length", str(len(payload)).encode())]
        raw_headers += [(k.lower().encode(), v.encode()) for k, v in headers.items()]
        await send({"type": "http.response.start", "status": status, "headers": raw_headers})
        await send({"type": "http.response.body", "body": payload})

    async def _read_body(self, scope: dict, receive: Any) -> bytes | None:
        """The body, or None when over the limit (from Content-Length, then while streaming)."""
        for name, value in scope["headers"]:
            if name == b"content-length":
                if value.isdigit() and int(value) > self.limit:
                    return None
                break
        chunks: list[bytes] = []
        size = 0
        while True:
            message = await receive()
            if message["type"] != "http.request":
                return b""
            chunk = message.get("body", b"")
            size += len(chunk)
            if size > self.limit:
                return None
            chunks.append(chunk)
            if not message.get("more_body", False):
                return chunks[0] if len(chunks) == 1 else b"".join(chunks)


def create_app(rt: BrainRuntime) -> BrainApp:
    return BrainApp(rt)


def _fastapi(rt: BrainRuntime, handler: ActHandler) -> FastAPI:
    settings, policy, m = rt.settings, rt.policy, rt.metrics
    app = FastAPIOffline(title="cerebra brain", version="0.1.0",
                  description="One camera image + an instruction -> a velocity command (SPEC section 3).")
    app.state.runtime = rt

    @app.post("/act", response_model=ActResponse, openapi_extra={"requestBody": {
        "required": True, "content": {_JSON: {"schema": ActRequest.model_json_schema()}}}},
        responses={400: {}, 413: {}, 422: {}, 502: {}, 503: {}, 504: {}})
    async def act(request: Request) -> Response:
        """Documented here; served by BrainApp's fast path (this route runs only if mounted elsewhere)."""
        t0 = time.perf_counter()
        body = await request.body()
        status, payload, headers = await handler.handle(body if len(body) <= settings.max_body_bytes else None, t0)
        return Response(payload, status_code=status, media_type=_JSON, headers=headers)

    @app.get("/health")
    async def health() -> Response:
        info: dict[str, Any] = {"ok": rt.error is None, "backend": policy.backend, "model": policy.model,
                                "ready": rt.ready, "device": policy.device, "queue_depth": rt.inflight,
                                "queue_capacity": rt.capacity, "load_s": rt.load_s, "workers": rt.workers,
                                "pid": os.getpid()}
        if rt.error:
            info["error"] = rt.error
        info.update(policy.health())
        return Response(json.dumps(info), status_code=200 if rt.ready else 503, media_type=_JSON)

    @app.post("/reset")
    async def reset() -> JSONResponse:
        """Clear the backend's per-episode state (LeRobot action queues, the adversary's RNG)."""
        if not rt.ready:
            return JSONResponse({"detail": "backend is not ready"}, status_code=503)
        await asyncio.get_running_loop().run_in_executor(rt.executor, policy.reset)
        return JSONResponse({"ok": True})

    @app.get("/metrics")
    async def metrics() -> Response:
        return Response(m.exposition(), media_type=CONTENT_TYPE_LATEST)

    return app
