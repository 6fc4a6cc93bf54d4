"""Async HTTP client for the brain's `POST /act`, on its own asyncio loop in its own thread.

The control tick submits a request and polls the returned future; it never waits
on the network (lockstep excepted, where the loop waits on purpose). A model's
garbage never becomes an action: every response is validated here.
"""

from __future__ import annotations

import asyncio
import base64
import concurrent.futures
import math
import threading
import time
from dataclasses import dataclass, field

import httpx

from .actions import Cmd


@dataclass
class BrainRequest:
    tag: int                      # instruction/episode generation the answer belongs to
    instruction: str
    jpeg: bytes
    sensor_context: dict | None
    started_at: float             # loop clock


@dataclass
class BrainResult:
    tag: int
    started_at: float
    latency_s: float              # wall-clock seconds
    ok: bool
    action: Cmd | None = None
    chunk: list[Cmd] = field(default_factory=list)
    action_dt_s: float | None = None
    model: str = ""
    reason: str = ""              # failure reason label: timeout, connect, http_500, bad_response, ...
    detail: str = ""


class BadResponseError(ValueError):
    pass


def _cmd(obj: object) -> Cmd:
    if not isinstance(obj, dict):
        raise BadResponseError("action is not an object")
    try:
        lin, ang = obj["linear_x"], obj["angular_z"]
    except KeyError as err:
        raise BadResponseError(f"action lacks {err.args[0]}") from None
    if isinstance(lin, bool) or isinstance(ang, bool) or not isinstance(lin, int | float) \
            or not isinstance(ang, int | float):
        raise BadResponseError("action values are not numbers")
    cmd = Cmd(float(lin), float(ang))
    if not cmd.finite:
        raise BadResponseError("action values are not finite")
    return cmd


def parse_act_response(body: object) -> tuple[Cmd, list[Cmd], float | None, str]:
    """Validate a 200 body of `POST /act`: (action, chunk, action_dt_s, model)."""
    if not isinstance(body, dict):
        raise BadResponseError("body is not a JSON object")
    action = _cmd(body.get("action"))
    chunk: list[Cmd] = []
    raw_chunk = body.get("actions")
    if raw_chunk is not None:
        if not isinstance(raw_chunk, list):
            raise BadResponseError("actions is not a list")
        chunk = [_cmd(a) for a in raw_chunk]
    dt = body.get("action_dt_s")
    if dt is not None:
        if isinstance(dt, bool) or not isinstance(dt, int | float) or not math.isfinite(dt) or dt <= 0:
            raise BadResponseError("action_dt_s is not a positive number")
        dt = float(dt)
    model = body.get("model")
    return action, chunk, dt, model if isinstance(model, str) else ""


class BrainClient:
    """Single-flight is the caller's job (BrainSchedule); this runs one request at a time anyway."""

    def __init__(self, url: str, timeout_s: float):
        self.url = url.rstrip("/") + "/act"
        self.timeout_s = timeout_s
        self._loop = asyncio.new_event_loop()
        self._thread = threading.Thread(target=self._run, name="brain-client", daemon=True)
        self._client: httpx.AsyncClient | None = None
        self._ready = threading.Event()

    def start(self) -> BrainClient:
        self._thread.start()
        self._ready.wait(5)
        return self

    def _run(self) -> None:
        asyncio.set_event_loop(self._loop)
        self._client = httpx.AsyncClient(timeout=httpx.Timeout(self.timeout_s), trust_env=False)
        self._ready.set()
        self._loop.run_forever()
        self._loop.run_until_complete(self._client.aclose())
        self._loop.close()

    def submit(self, req: BrainRequest) -> concurrent.futures.Future[BrainResult]:
        return asyncio.run_coroutine_threadsafe(self._act(req), self._loop)

    async def _act(self, req: BrainRequest) -> BrainResult:
        t0 = time.perf_counter()

        def fail(reason: str, detail: str) -> BrainResult:
            return BrainResult(req.tag, req.started_at, time.perf_counter() - t0, False, reason=reason,
                               detail=detail[:300])

        payload: dict = {"instruction": req.instruction, "image_b64": base64.b64encode(req.jpeg).decode("ascii"),
                         "timestamp": time.time()}
        if req.sensor_context is not None:
            payload["sensor_context"] = req.sensor_context
        assert self._client is not None
        try:
            resp = await self._client.post(self.url, json=payload)
        except httpx.TimeoutException:
            return fail("timeout", f"no answer within {self.timeout_s:g}s")
        except httpx.TransportError as err:
            return fail("connect", f"{type(err).__name__}: {err}")
        except Exception as err:  # any client failure is a failed request, never a crash
            return fail("other", f"{type(err).__name__}: {err}")
        if resp.status_code != 200:
            try:
                detail = str(resp.json().get("detail", ""))
            except Exception:
                detail = resp.text[:200]
            return fail(f"http_{resp.status_code}", f"HTTP {resp.status_code}: {detail}")
        try:
            action, chunk, dt, model = parse_act_response(resp.json())
        except BadResponseError as err:
            return fail("bad_response", str(err))
        except ValueError as err:
            return fail("bad_response", f"not JSON: {err}")
        return BrainResult(req.tag, req.started_at, time.perf_counter() - t0, True, action, chunk, dt, model)

    def close(self) -> None:
        if self._thread.is_alive():
            self._loop.call_soon_threadsafe(self._loop.stop)
            self._thread.join(5)
