"""The brain coordinator: request schedule, the request in flight, the action cache and tagging.

Every answer carries the tag of the instruction/episode it was asked for; an answer whose tag
is no longer current is discarded. All state is guarded by one lock, so an instruction change
and the tick's use of the cache never interleave.
"""

from __future__ import annotations

import concurrent.futures
import logging
import threading
from collections.abc import Callable
from dataclasses import dataclass

from .actions import ActionCache, BrainSchedule, Cmd
from .brain import BrainClient, BrainRequest, BrainResult
from .image import jpeg_for_brain
from .inputs import Instruction
from .metrics import Metrics
from .settings import CerebellumSettings
from .simlink import ObsRecord

log = logging.getLogger("cerebra.cerebellum.brain")

BrainFuture = concurrent.futures.Future[BrainResult]


@dataclass
class BrainStats:
    """What the status reports about the brain."""

    latency_ms: float = 0.0     # the last successful request
    model: str = ""
    error: str = ""             # the last failure ("" after a success)
    requests: int = 0
    failures: int = 0


@dataclass(frozen=True)
class BrainStep:
    """The brain's part of one tick."""

    instruction: Instruction
    taken: tuple[Cmd, float] | None     # the action for this tick and its age
    queued: int


class BrainCoordinator:
    def __init__(self, cfg: CerebellumSettings, metrics: Metrics, clock_of: Callable[[ObsRecord], float]) -> None:
        self.cfg = cfg
        self.metrics = metrics
        self.clock_of = clock_of
        self.client = BrainClient(cfg.brain_url, cfg.brain_timeout_s) if cfg.brain_url else None
        self.lock = threading.Lock()
        self.cache = ActionCache(cfg.freshness_s, cfg.period_s, cfg.chunk_overlap, cfg.chunk_blend_weight)
        self.schedule = BrainSchedule(1.0 / cfg.brain_hz, cfg.brain_backoff_s)
        self.instruction = Instruction()
        self.tag = 0
        self.stats = BrainStats()
        self._future: BrainFuture | None = None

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
            self._invalidate()
            return self.instruction

    def new_episode(self) -> None:
        with self.lock:
            self._invalidate()

    def _invalidate(self) -> None:
        """Drop brain state (lock held): answers to requests already in flight are discarded."""
        self.tag += 1
        self.cache.clear()
        self.schedule.reset()

    # ---- one tick ----------------------------------------------------------------------------
    def step(self, now: float, rec: ObsRecord | None,
             wait: Callable[[BrainFuture | None], None]) -> BrainStep:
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
        try:
            res = fut.result()
        except Exception as err:  # the client never raises; be safe anyway
            res = BrainResult(-1, now, 0.0, False, reason="other", detail=str(err))
        self.schedule.finished(now, res.ok)
        if not res.ok:
            self.stats.failures += 1
            self.stats.error = res.detail or res.reason
            self.metrics.brain_failures.labels(res.reason).inc()
            log.debug("brain request failed: %s", res.detail)
            return
        self.metrics.brain_latency.observe(res.latency_s)
        self.stats.latency_ms = res.latency_s * 1000.0
        self.stats.model = res.model
        self.stats.error = ""
        if res.tag != self.tag:
            return   # answer to an old instruction or episode
        if res.chunk:
            self.cache.put_chunk(res.chunk, res.action_dt_s, now)
        elif res.action is not None:
            self.cache.put_single(res.action, now)

    def _maybe_request(self, now: float, rec: ObsRecord | None, instr: Instruction) -> None:
        """Start a brain request when one is due (lock held)."""
        if self.client is None or not instr.text or rec is None or self._future is not None:
            return
        if not self.schedule.due(now, self.cache.needs_refill(now, self.cfg.chunk_threshold)):
            return
        obs_age = now - self.clock_of(rec)
        frame_age = obs_age + max(0.0, rec.sim_time - rec.frame_stamp) if rec.frame_stamp else obs_age
        jpeg = jpeg_for_brain(rec.jpeg, self.cfg.jpeg_quality, self.cfg.reencode_jpeg) if rec.jpeg else None
        if jpeg is None or frame_age > self.cfg.max_image_age_s:
            self.metrics.brain_skipped.labels("no_frame" if jpeg is None else "stale_frame").inc()
            self.schedule.started(now)
            self.schedule.finished(now, False)   # retry after the backoff
            return
        req = BrainRequest(self.tag, instr.text, jpeg, self._sensor_context(rec, obs_age), now)
        self.schedule.started(now)
        self.stats.requests += 1
        self.metrics.brain_requests.inc()
        self._future = self.client.submit(req)

    def _sensor_context(self, rec: ObsRecord, obs_age: float) -> dict[str, object] | None:
        if not self.cfg.send_sensor_context:
            return None
        scan_age = obs_age + max(0.0, rec.sim_time - rec.scan.stamp)
        ctx: dict[str, object] = {"source": "laser_scan",
                                  "scan": rec.scan.summary(self.cfg.obstacle_distance_m, scan_age)}
        if rec.odom_v is not None and rec.odom_omega is not None:
            ctx["odom"] = {"v": rec.odom_v, "omega": rec.odom_omega}   # a policy's velocity state
        return ctx
