"""Async HTTP client for the brain's `POST /act`, on its own asyncio loop in its own thread.

The control tick submits a request and polls the returned future; it never waits
on the network (lockstep excepted, where the loop waits on purpose). A model's
garbage never becomes an action: every response is validated here.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import json
import logging
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import httpx

from .actions import Cmd

log = logging.getLogger("cerebra.cerebellum.brain")


# Outcomes of a brain request (Status.brain_outcomes keys, the `outcome` label), besides "http_<code>".
OK, TIMEOUT, UNREACHABLE, BAD_ANSWER, STALE = "ok", "timeout", "unreachable", "bad_answer", "stale"
BAD_IMAGE = "bad_image"   # a 200 answer with `image_error`: the brain could not use the frame (its zero action unused)
OUTCOMES: tuple[str, ...] = (OK, TIMEOUT, UNREACHABLE, BAD_ANSWER, STALE, BAD_IMAGE)
BRAIN_HTTP_CODES = (400, 413, 422, 500, 502, 503, 504)   # the error codes the brain documents
MAX_DEBUG_BYTES = 64 * 1024   # an answer's `debug` beyond this (as JSON text) is dropped
MAX_ANSWER_BYTES = 1024 * 1024   # a `POST /act` answer body beyond this is a bad answer, read no further
MAX_ACTION_DT_S = 1.0         # chunk actions further apart than this are a bad answer


def http_outcome(code: int) -> str:
    return f"http_{code}"


def known_outcomes() -> tuple[str, ...]:
    """Every outcome label known in advance (metrics start them at 0)."""
    return OUTCOMES + tuple(http_outcome(c) for c in BRAIN_HTTP_CODES)


class AnswerTooLargeError(Exception):
    """The brain's answer is larger than MAX_ANSWER_BYTES."""


@dataclass(frozen=True)
class ChunkLimits:
    """What a chunk may hold: longer chunks or denser actions are bad answers."""

    max_len: int = 100
    min_dt_s: float = 0.01
    max_dt_s: float = MAX_ACTION_DT_S


@dataclass
class BrainRequest:
    tag: int                      # instruction/episode generation the answer belongs to
    body: dict[str, object]       # the `POST /act` JSON body, less its timestamp (added when sent)
    started_at: float             # loop clock, when the request went out
    captured_at: float = 0.0      # loop clock, when its frame was captured (the actions' time base)
    episode_id: str = ""          # episode and sim time of the observation it was built from
    sim_time: float = 0.0

    @property
    def instruction(self) -> object:
        return self.body.get("instruction")

    @property
    def sensor_context(self) -> object:
        return self.body.get("sensor_context")


# Validates a 200 body of `POST /act`: (action, chunk, action_dt_s, model); BadResponseError if unusable.
type Parser[A] = Callable[[object, ChunkLimits], tuple[A, list[A], float | None, str]]


@dataclass
class BrainResult[A]:
    tag: int
    started_at: float
    latency_s: float              # wall-clock seconds
    ok: bool
    action: A | None = None
    chunk: list[A] = field(default_factory=list)
    action_dt_s: float | None = None
    model: str = ""
    reason: str = ""              # failure outcome: timeout, unreachable, http_<code>, bad_answer
    detail: str = ""
    captured_at: float = 0.0      # copied from the request
    debug: str = ""               # the answer's `debug` object as JSON text ("" = none or too large)
    done: str | None = None       # the answer's `done` reason: the brain says the task is done (None = not done)
    progress: str = ""            # the answer's `progress` text ("" = none)
    images_used: bool = True      # false: the answer says it never depends on the pixels (frames on demand)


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


def parse_act_response(body: object, limits: ChunkLimits = ChunkLimits()) -> tuple[Cmd, list[Cmd], float | None, str]:
    """Validate a 200 body of `POST /act`: (action, chunk, action_dt_s, model)."""
    if not isinstance(body, dict):
        raise BadResponseError("body is not a JSON object")
    action = _cmd(body.get("action"))
    chunk = [_cmd(a) for a in chunk_rows(body, limits)]
    model = body.get("model")
    return action, chunk, action_dt(body, limits), model if isinstance(model, str) else ""


def chunk_rows(body: dict[str, object], limits: ChunkLimits) -> list[object]:
    """The answer's `actions` list (empty when absent), within the length limit."""
    raw_chunk = body.get("actions")
    if raw_chunk is None:
        return []
    if not isinstance(raw_chunk, list):
        raise BadResponseError("actions is not a list")
    if len(raw_chunk) > limits.max_len:
        raise BadResponseError(f"chunk of {len(raw_chunk)} actions, more than {limits.max_len}")
    return raw_chunk


def action_dt(body: dict[str, object], limits: ChunkLimits) -> float | None:
    """The answer's `action_dt_s`: None when absent, else a positive number no denser than the limit."""
    dt = body.get("action_dt_s")
    if dt is None:
        return None
    if isinstance(dt, bool) or not isinstance(dt, int | float) or not math.isfinite(dt) or dt <= 0:
        raise BadResponseError("action_dt_s is not a positive number")
    if dt < limits.min_dt_s:
        raise BadResponseError(f"action_dt_s {dt:g} s below the minimum spacing {limits.min_dt_s:g} s")
    if dt > limits.max_dt_s:
        raise BadResponseError(f"action_dt_s {dt:g} s above the maximum spacing {limits.max_dt_s:g} s")
    return float(dt)


def debug_json(body: object, limit: int = MAX_DEBUG_BYTES) -> str:
    """An answer's optional `debug` object as compact JSON text; "" when absent, not an object, not
    plain JSON (NaN) or larger than `limit` bytes. Never a reason to refuse the action."""
    dbg = body.get("debug") if isinstance(body, dict) else None
    if not isinstance(dbg, dict):
        return ""
    try:
        text = json.dumps(dbg, separators=(",", ":"), allow_nan=False)
    except (TypeError, ValueError):
        return ""
    return text if len(text.encode()) <= limit else ""


MAX_TASK_TEXT = 200   # a `done.reason` or `progress` is cut to this many characters


def task_signal(body: object) -> tuple[str | None, str]:
    """An answer's optional task fields: (`done.reason` when `done` is an object, else None; `progress`
    text). Anything else is ignored: a malformed `done` is "not done", never a reason to refuse the action."""
    if not isinstance(body, dict):
        return None, ""
    done, progress = body.get("done"), body.get("progress")
    reason: str | None = None
    if isinstance(done, dict):
        r = done.get("reason")
        reason = r[:MAX_TASK_TEXT] if isinstance(r, str) and r.strip() else "done"
    return reason, progress[:MAX_TASK_TEXT] if isinstance(progress, str) else ""


class BrainClient[A]:
    """Single-flight is the caller's job (BrainSchedule); this runs one request at a time anyway.
    `parse` validates an answer into the robot's actions (parse_act_response: the mobile base's twists)."""

    def __init__(self, url: str, timeout_s: float, parse: Parser[A], limits: ChunkLimits = ChunkLimits()):
        self.parse: Parser[A] = parse
        self.url = url.rstrip("/") + "/act"
        self.reset_url = url.rstrip("/") + "/reset"
        self.timeout_s = timeout_s
        self.limits = limits
        self._reset: asyncio.Future[None] | None = None   # the last reset, awaited before the next /act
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

    def submit(self, req: BrainRequest) -> concurrent.futures.Future[BrainResult[A]]:
        return asyncio.run_coroutine_threadsafe(self._act(req), self._loop)

    def reset(self) -> None:
        """`POST /reset` (the backend's per-episode state), in the background; it lands before the next /act."""
        if self._thread.is_alive():
            self._loop.call_soon_threadsafe(self._start_reset)

    def _start_reset(self) -> None:
        self._reset = asyncio.ensure_future(self._post_reset(self._reset))

    async def _post_reset(self, previous: asyncio.Future[None] | None) -> None:
        if previous is not None:
            await previous
        assert self._client is not None
        try:
            resp = await self._client.post(self.reset_url)
            if resp.status_code != 200:
                log.info("brain reset answered HTTP %d", resp.status_code)
        except Exception as err:  # a failed reset never stops the loop
            log.info("brain reset failed: %s: %s", type(err).__name__, err)

    async def _act(self, req: BrainRequest) -> BrainResult[A]:
        if self._reset is not None:
            await self._reset
        t0 = time.perf_counter()

        def fail(reason: str, detail: str) -> BrainResult[A]:
            return BrainResult(req.tag, req.started_at, time.perf_counter() - t0, False, reason=reason,
                               detail=detail[:300], captured_at=req.captured_at)

        payload = {**req.body, "timestamp": time.time()}
        assert self._client is not None
        try:
            resp, content = await self._post_bounded(payload)
        except AnswerTooLargeError as err:
            return fail(BAD_ANSWER, str(err))
        except httpx.ConnectTimeout:
            return fail(UNREACHABLE, f"cannot connect within {self.timeout_s:g}s")
        except httpx.TimeoutException:
            return fail(TIMEOUT, f"no answer within {self.timeout_s:g}s")
        except Exception as err:  # transport or any other client failure: a failed request, never a crash
            return fail(UNREACHABLE, f"{type(err).__name__}: {err}")
        if resp.status_code != 200:
            try:
                detail = str(json.loads(content).get("detail", ""))
            except Exception:
                detail = content[:200].decode(errors="replace")
            return fail(http_outcome(resp.status_code), f"HTTP {resp.status_code}: {detail}")
        try:
            body = json.loads(content)
            if isinstance(body, dict) and isinstance(body.get("image_error"), str):
                return fail(BAD_IMAGE, f"the brain could not use the image: {body['image_error']}")
            action, chunk, dt, model = self.parse(body, self.limits)
        except BadResponseError as err:
            return fail(BAD_ANSWER, str(err))
        except ValueError as err:   # not JSON, or an integer of more than 4300 digits
            return fail(BAD_ANSWER, f"not JSON: {err}")
        except (OverflowError, TypeError) as err:   # a JSON integer too large for a float, and the like
            return fail(BAD_ANSWER, f"unusable number: {err}")
        done, progress = task_signal(body)
        return BrainResult(req.tag, req.started_at, time.perf_counter() - t0, True, action, chunk, dt, model,
                           captured_at=req.captured_at, debug=debug_json(body), done=done, progress=progress,
                           images_used=body.get("images_used") is not False)

    async def _post_bounded(self, payload: dict[str, object]) -> tuple[httpx.Response, bytes]:
        """POST /act and read at most MAX_ANSWER_BYTES of the answer (AnswerTooLargeError beyond:
        from Content-Length before reading, or once that much has arrived)."""
        assert self._client is not None
        async with self._client.stream("POST", self.url, json=payload) as resp:
            declared = resp.headers.get("content-length", "")
            if declared.isdigit() and int(declared) > MAX_ANSWER_BYTES:
                raise AnswerTooLargeError(f"answer of {int(declared)} bytes, more than {MAX_ANSWER_BYTES}")
            parts, size = [], 0
            async for part in resp.aiter_bytes():
                size += len(part)
                if size > MAX_ANSWER_BYTES:
                    raise AnswerTooLargeError(f"answer larger than {MAX_ANSWER_BYTES} bytes")
                parts.append(part)
            return resp, b"".join(parts)

    def close(self) -> None:
        if self._thread.is_alive():
            self._loop.call_soon_threadsafe(self._loop.stop)
            self._thread.join(5)
