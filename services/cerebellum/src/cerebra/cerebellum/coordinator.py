"""The brain coordinator: request schedule, the request in flight, the action cache and tagging.

Every answer carries the tag of the instruction/episode it was asked for; an answer whose tag
is no longer current is discarded. All state is guarded by one lock, so an instruction change
and the tick's use of the cache never interleave.
"""

from __future__ import annotations

import base64
import concurrent.futures
import logging
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

from .actions import ActionCache, BrainSchedule
from .brain import BAD_ANSWER, OK, STALE, UNREACHABLE, BrainClient, BrainRequest, BrainResult, ChunkLimits, Parser
from .inputs import Instruction, Timed
from .metrics import NO_FRAME, STALE_FRAME, Metrics
from .settings import CerebellumSettings

log = logging.getLogger("cerebra.cerebellum.brain")

BrainFuture = concurrent.futures.Future[BrainResult[Any]]
# An answer that could not be used: the next request keeps to the rate (no re-request storm).
_KEEP_RATE = frozenset({BAD_ANSWER, STALE})


class Brain(Protocol):
    """The brain as the coordinator uses it (BrainClient)."""

    def start(self) -> object: ...
    def close(self) -> None: ...
    def submit(self, req: BrainRequest) -> BrainFuture: ...
    def reset(self) -> None: ...


class RequestBuilder[R: Timed](Protocol):
    """What one robot sends the brain: the `POST /act` body for an observation."""

    # True: a brain whose answers say `images_used: false` is sent the latest frames the loop has
    # (no new ones are rendered for it), their age counted as the observation's (the arm).
    skips_frames_for_blind_brains: bool

    def body(self, rec: R, instruction: str, obs_age: float,
             images_ignored: bool = False) -> tuple[dict[str, object] | None, float]:
        """(the body less its timestamp, or None when there is no frame to send; the frame's age, s)."""
        ...


@dataclass
class BrainStats:
    """What the status reports about the brain."""

    latency_ms: float = 0.0     # the last successful request
    model: str = ""
    error: str = ""             # the last failure ("" after a success)
    requests: int = 0
    failures: int = 0
    outcomes: dict[str, int] = field(default_factory=dict)   # every request by outcome (brain.OUTCOMES, http_<code>)

    def count(self, outcome: str) -> None:
        self.outcomes[outcome] = self.outcomes.get(outcome, 0) + 1
        if outcome != OK:
            self.failures += 1


@dataclass(frozen=True)
class BrainDebug:
    """The latest `debug` of a successful answer (JSON text, "" = none) and the episode and sim time
    of the observation its request was built from."""

    json: str = ""
    episode_id: str = ""
    sim_time: float = 0.0


@dataclass(frozen=True)
class BrainStep[A]:
    """The brain's part of one tick."""

    instruction: Instruction
    taken: tuple[A, float] | None     # the action for this tick and its age
    queued: int


class BrainCoordinator[R: Timed, A]:
    """`builder` and `parse` are the robot's request body and answer check (no default: each robot's
    loop gives its own, navbrain.py's or armbrain.py's); `tick_s` the control period (the settings' by default). `frame_wait_s` (frames on
    demand): a request that falls due without a usable frame waits this long for the one asked for
    (`waiting_for_frame`) before it counts as skipped and backs off; 0: it never waits."""

    def __init__(self, cfg: CerebellumSettings, metrics: Metrics, clock_of: Callable[[R], float],
                 builder: RequestBuilder[R], parse: Parser[A], client: Brain | None = None,
                 tick_s: float | None = None, frame_wait_s: float = 0.0) -> None:
        self.cfg = cfg
        self.metrics = metrics
        self.clock_of = clock_of
        self.builder = builder
        limits = ChunkLimits(cfg.max_chunk_len, cfg.min_action_dt_s)
        self.client: Brain | None = client or (
            BrainClient(cfg.brain_url, cfg.brain_timeout_s, parse, limits) if cfg.brain_url else None)
        self.lock = threading.Lock()
        self.cache: ActionCache[Any] = ActionCache(cfg.freshness_s, tick_s or cfg.period_s, cfg.chunk_overlap,
                                                   cfg.chunk_blend_weight)
        self.schedule = BrainSchedule(1.0 / cfg.brain_hz, cfg.brain_backoff_s)
        self.instruction = Instruction()
        self.tag = 0
        self.stats = BrainStats()
        self._future: BrainFuture | None = None
        self._request: BrainRequest | None = None   # the request in flight (what its answer belongs to)
        self._debug = BrainDebug()
        self._done: str | None = None   # the brain said the current instruction is done (its reason)
        self._progress = ""
        self.frame_wait_s = frame_wait_s
        self._frame_wait_until: float | None = None   # a due request waits for its frame until then
        self.answered = 0   # requests answered (any outcome): each one has used up the frame it was sent with
        # The brain's last answer said its answers never depend on the pixels: no frames are asked for it.
        self.images_ignored = False

    def start(self) -> None:
        if self.client:
            self.client.start()

    def close(self) -> None:
        if self.client:
            self.client.close()

    # ---- instruction and episode -------------------------------------------------------------
    def set_instruction(self, text: str, ident: str = "") -> Instruction:
        """New (or, with empty text, no) instruction: cached actions dropped, next request due now."""
        with self.lock:
            self.instruction = self.instruction.replaced_by(text, ident)
            self._invalidate(reset_brain=bool(text))
            return self.instruction

    def end_instruction(self, instr: Instruction) -> Instruction | None:
        """Clear `instr` (its task ended) unless another instruction replaced it meanwhile: the cleared
        instruction, or None when it was no longer current."""
        with self.lock:
            if instr.gen != self.instruction.gen:
                return None
            self.instruction = self.instruction.replaced_by("")
            self._invalidate(reset_brain=False)
            return self.instruction

    def new_episode(self) -> None:
        with self.lock:
            self._debug = BrainDebug()
            self._invalidate(reset_brain=True)

    @property
    def debug(self) -> BrainDebug:
        with self.lock:
            return self._debug

    def task_signal(self, instr: Instruction) -> tuple[str | None, str]:
        """(the brain's done reason, its progress text) for `instr` since it was set; (None, "") once
        another instruction replaced it."""
        with self.lock:
            if instr.gen != self.instruction.gen:
                return None, ""
            return self._done, self._progress

    def _invalidate(self, reset_brain: bool) -> None:
        """Drop brain state (lock held): answers to requests already in flight are discarded.
        `reset_brain`: also clear the backend's per-episode state (`POST /reset`)."""
        self.tag += 1
        self._done, self._progress = None, ""
        self.cache.clear()
        self.schedule.reset()
        self._frame_wait_until = None
        if reset_brain and self.client is not None:
            self.client.reset()
            self.metrics.brain_resets.inc()

    # ---- frames on demand ----------------------------------------------------------------------
    def frame_due(self, at: float, takes: int = 0) -> bool:
        """A brain request may fall due by `at` (the clock of an observation to come, `takes` ticks
        before it), so that observation should bring a frame: rate, chunk refill and backoff as the
        next ticks will see them."""
        with self.lock:
            if self.client is None or not self.instruction.text:
                return False
            if self.images_ignored and self._frame_wait_until is None:
                return False   # the latest frames do (one is asked only when there is none at all)
            return self.schedule.due_by(at, self.cache.refill_due(at, self.cfg.chunk_threshold, takes))

    @property
    def waiting_for_frame(self) -> bool:
        """A request fell due and waits for the frame asked for."""
        return self._frame_wait_until is not None

    # ---- one tick ----------------------------------------------------------------------------
    def step(self, now: float, rec: R | None,
             wait: Callable[[BrainFuture | None], None]) -> BrainStep[A]:
        """Collect a finished answer, start a due request (`wait` may await it), take this tick's action."""
        with self.lock:
            instr = self.instruction
            self._collect(now)
            self._maybe_request(now, rec, instr)
            fut = self._future
        wait(fut)
        with self.lock:
            self._collect(now)
            taken = self.cache.take(now) if instr.text else None
            return BrainStep(instr, taken, self.cache.queued())

    def _collect(self, now: float) -> None:
        """Apply a finished brain request (lock held)."""
        fut = self._future
        if fut is None or not fut.done():
            return
        self._future = None
        self.answered += 1
        req, self._request = self._request, None
        try:
            res = fut.result()
        except Exception as err:  # the client never raises; be safe anyway
            res = BrainResult(-1, now, 0.0, False, reason=UNREACHABLE, detail=str(err))
        outcome = self._apply(res, now) if res.ok else res.reason
        if not res.ok:
            self.images_ignored = False   # a brain that failed may come back another one: frames again
        if outcome == OK and res.debug and req is not None and res.tag == self.tag:
            self._debug = BrainDebug(res.debug, req.episode_id, req.sim_time)
        self.schedule.finished(now, outcome == OK, keep_rate=outcome in _KEEP_RATE)
        self.stats.count(outcome)
        self.metrics.brain_requests.labels(outcome).inc()
        if outcome != OK:
            self.stats.error = res.detail or outcome
            self.metrics.brain_failures.labels(outcome).inc()
            log.debug("brain request failed: %s", self.stats.error)

    def _apply(self, res: BrainResult[A], now: float) -> str:
        """Cache a successful answer's actions: OK, or STALE when none is fresh any more."""
        self.metrics.brain_latency.observe(res.latency_s)
        self.images_ignored = not res.images_used and self.builder.skips_frames_for_blind_brains
        self.stats.latency_ms = res.latency_s * 1000.0
        self.stats.model = res.model
        self.stats.error = ""
        if res.tag != self.tag:
            return OK   # an answer to an old instruction or episode: fine, but not used
        if res.done is not None:
            self._done = res.done
        if res.progress:
            self._progress = res.progress
        if res.chunk:
            usable = self.cache.put_chunk(res.chunk, res.action_dt_s, now, res.captured_at) > 0
        else:
            usable = res.action is not None and self.cache.put_single(res.action, now, res.captured_at)
        if not usable:
            res.detail = stale_detail(now - res.captured_at, self.cfg.freshness_s, len(res.chunk),
                                      res.action_dt_s or self.cache.tick_s)
            return STALE
        return OK

    def _maybe_request(self, now: float, rec: R | None, instr: Instruction) -> None:
        """Start a brain request when one is due (lock held)."""
        if self.client is None or not instr.text or rec is None or self._future is not None:
            return
        if not self.schedule.due(now, self.cache.needs_refill(now, self.cfg.chunk_threshold)):
            return
        body, frame_age = self.builder.body(rec, instr.text, now - self.clock_of(rec), self.images_ignored)
        if body is None or frame_age > self.cfg.max_image_age_s:
            if self.frame_wait_s > 0:
                if self._frame_wait_until is None:
                    self._frame_wait_until = now + self.frame_wait_s
                if now < self._frame_wait_until:
                    return   # the frame asked for is on its way: the request goes out with it
            self._frame_wait_until = None
            self.metrics.brain_skipped.labels(NO_FRAME if body is None else STALE_FRAME).inc()
            self.schedule.started(now)
            self.schedule.finished(now, False)   # retry after the backoff
            return
        req = BrainRequest(self.tag, body, now, now - frame_age, rec.episode_id, rec.sim_time)
        self._frame_wait_until = None
        self.schedule.started(now)
        self.stats.requests += 1
        self._request = req
        self._future = self.client.submit(req)


def b64(data: bytes) -> str:
    return base64.b64encode(data).decode("ascii")


def stale_detail(age_s: float, freshness_s: float, chunk_len: int = 0, dt_s: float = 0.0) -> str:
    """Why an answer came too late, quoting the limit it passed: the freshness, or for a chunk that came
    within it, the slot of its last action ((n + 1) * dt after the frame, ActionCache.put_chunk)."""
    if chunk_len and dt_s > 0 and age_s < freshness_s:
        last_due = min((chunk_len + 1) * dt_s, freshness_s)
        return (f"stale: answer to a frame {age_s:.2f} s old, after the slot of the last of its {chunk_len} "
                f"actions ({dt_s:g} s apart: {last_due:.2f} s after the frame)")
    return f"stale: answer to a frame {age_s:.2f} s old (freshness {freshness_s:g} s)"
