"""The control loop: ties the sim stream, the brain client and the pure controller together.

Realtime: ticks at control_hz on time.monotonic(), each fired by the arrival of a
fresh observation (so the twist answers the newest scan at once), with a fallback
on the monotonic grid when none comes. Lockstep: one tick per observation on sim time.
"""

from __future__ import annotations

import concurrent.futures
import gc
import logging
import math
import queue
import sys
import threading
import time
import uuid
from dataclasses import dataclass

import grpc

from .actions import ZERO, ActionCache, BrainSchedule, Cmd
from .brain import BrainClient, BrainRequest, BrainResult
from .control import Controller, Decision, Source, TickInput
from .image import jpeg_for_brain
from .metrics import Metrics
from .settings import CerebellumSettings
from .simlink import ObsRecord, SimLink

log = logging.getLogger("cerebra.cerebellum.loop")

TICK_EARLY_FRAC = 0.3   # a fresh observation up to this much of a period early starts the tick
TICK_LATE_FRAC = 0.15   # without one, the tick waits at most this much of a period past due
REALTIME_TWIST_TIMEOUT_S = 0.25


def tune_interpreter() -> None:
    """Interpreter settings for a steady realtime loop, called once everything is imported and started.

    Short GIL slices (0.5 ms, not 5 ms) so the tick thread wakes on time while the stream and brain
    threads work; and everything alive after start-up frozen out of the cyclic GC, so an occasional
    full collection walks only what the loop made since, not every module, not for milliseconds.
    """
    sys.setswitchinterval(0.0005)
    gc.collect()
    gc.freeze()


def tick_wait(now: float, due: float, fresh_recv: float | None, early: float, late: float,
              same_rate: bool) -> float:
    """Seconds until the realtime tick due at `due` fires (<= 0: now).

    `fresh_recv` is the arrival time of an observation not ticked yet (None when there is none).
    One that arrives within `early` before `due` or any time after fires the tick at once. One that
    came earlier still is used at the window's start when the sensor runs at the control rate
    (`same_rate`: each such tick moves the phase `early` toward the sensor's, so ticks lock onto
    arrivals within a few periods), or on the grid at `due` when it runs faster. Without one the
    tick waits until `due + late` and then runs anyway.
    """
    if fresh_recv is not None and fresh_recv >= due - early:
        return 0.0
    if fresh_recv is not None:
        return (due - early if same_rate else due) - now
    return due + late - now


@dataclass
class Snapshot:
    """What GetStatus / WatchStatus report; replaced (not mutated) after every tick."""

    instruction: str = ""
    instruction_id: str = ""
    instruction_set_at: float = 0.0
    lin: float = 0.0
    ang: float = 0.0
    source: str = "stop"
    reason: str = ""
    brain_latency_ms: float = 0.0
    brain_action_age_s: float = -1.0
    last_brain_error: str = ""
    front_min: float = math.inf
    left_min: float = math.inf
    right_min: float = math.inf
    global_min: float = math.inf
    obstacle_front: bool = False
    control_hz: float = 10.0
    last_period_ms: float = 0.0
    last_compute_ms: float = 0.0
    overruns: int = 0
    ticks: int = 0
    sim_connected: bool = False
    observation_age_s: float = -1.0
    episode_id: str = ""
    sim_time: float = 0.0
    brain_model: str = ""
    queued_actions: int = 0
    brain_requests: int = 0
    brain_failures: int = 0
    lockstep: bool = False
    safety_scale: float = 1.0


@dataclass
class Instruction:
    text: str = ""
    id: str = ""
    set_at: float = 0.0
    gen: int = 0


@dataclass
class TickRecord:
    """Per-tick timing for benchmarks (kept only when `record` is on)."""

    start: float
    obs_seq: int
    obs_recv: float
    sent: float
    compute_s: float
    source: str
    fresh_obs: bool
    scan: object = None


class CerebellumLoop:
    def __init__(self, cfg: CerebellumSettings, metrics: Metrics | None = None, record: bool = False):
        self.cfg = cfg
        self.metrics = metrics or Metrics()
        self.controller = Controller(cfg)
        self.cache = ActionCache(cfg.freshness_s, cfg.period_s, cfg.chunk_overlap, cfg.chunk_blend_weight)
        self.schedule = BrainSchedule(1.0 / cfg.brain_hz, cfg.brain_backoff_s)
        self.brain = BrainClient(cfg.brain_url, cfg.brain_timeout_s) if cfg.brain_url else None
        self.sim = SimLink(cfg.sim_addr, self._on_obs, self._on_sim_state, cfg.front_sector_deg, cfg.side_sector_deg)
        self._lock = threading.Lock()          # instruction, cache, schedule, tag
        self._wake = threading.Condition()     # new observation or instruction change
        self._latest: ObsRecord | None = None
        self._obs_period_ema: float | None = None
        self._instr = Instruction()
        self._tag = 0
        self._episode: str | None = None
        self._brain_future: concurrent.futures.Future[BrainResult] | None = None
        self._last_sent: Cmd | None = ZERO if cfg.lockstep else None
        self._twist_future: grpc.Future | None = None   # the realtime twist in flight
        self._running = False
        self._thread = threading.Thread(target=self._run, name="control-loop", daemon=True)
        self.snapshot = Snapshot(control_hz=cfg.control_hz, lockstep=cfg.lockstep)
        self._subs: list[queue.Queue[Snapshot]] = []
        self._subs_lock = threading.Lock()
        self.record = record
        self.records: list[TickRecord] = []
        self.twist_acks_s: list[float] = []   # realtime SendTwist round trips (with record=True)
        self._brain_latency_ms = 0.0
        self._brain_model = ""
        self._brain_error = ""
        self._brain_requests = 0
        self._brain_failures = 0
        self._ticks = 0
        self._overruns = 0
        self._last_tick_start: float | None = None
        self._last_ticked_seq = -1

    # ---- lifecycle -------------------------------------------------------------------------------
    def start(self) -> CerebellumLoop:
        self._running = True
        if self.brain:
            self.brain.start()
        self.sim.start()
        self._thread.start()
        return self

    def stop(self, send_stop: bool = True) -> None:
        """Stop ticking, then (if asked) send the robot a stop twist."""
        self._running = False
        with self._wake:
            self._wake.notify_all()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(max(5.0, self.cfg.brain_timeout_s + 2 if self.cfg.lockstep else 5.0))
        if send_stop:
            self._await_twist_ack(REALTIME_TWIST_TIMEOUT_S)   # the stop must be the last twist the sim gets
            try:
                self.sim.send_twist(0.0, 0.0, timeout_s=2.0)
                log.info("stop twist sent")
            except grpc.RpcError as err:
                log.warning("could not send the stop twist: %s", err.code())
        self.sim.close()
        if self.brain:
            self.brain.close()

    @property
    def running(self) -> bool:
        return self._running and self._thread.is_alive()

    # ---- inputs ---------------------------------------------------------------------------------
    def _on_obs(self, rec: ObsRecord) -> None:
        prev = self._latest
        if prev is not None and prev.seq != rec.seq and 0 < rec.recv_mono - prev.recv_mono < 1.0:
            gap = rec.recv_mono - prev.recv_mono   # the sensor's period, for the realtime tick's phase lock
            ema = self._obs_period_ema
            self._obs_period_ema = gap if ema is None else 0.9 * ema + 0.1 * gap
        with self._wake:
            self._latest = rec
            self._wake.notify_all()

    def _on_sim_state(self, up: bool) -> None:
        self.metrics.sim_connected.set(1 if up else 0)
        if up:
            self.metrics.sim_reconnects.inc()
        with self._wake:
            self._wake.notify_all()

    def set_instruction(self, text: str, ident: str = "") -> Instruction:
        """New instruction: cached brain actions dropped at once, next brain request due now."""
        with self._lock:
            gen = self._instr.gen + 1
            self._instr = Instruction(text, ident or uuid.uuid4().hex[:12], time.time(), gen)
            self._invalidate()
            instr = self._instr
        self.metrics.instruction_active.set(1)
        with self._wake:
            self._wake.notify_all()
        return instr

    def clear_instruction(self) -> Instruction:
        with self._lock:
            self._instr = Instruction(gen=self._instr.gen + 1)
            self._invalidate()
            instr = self._instr
        self.metrics.instruction_active.set(0)
        with self._wake:
            self._wake.notify_all()
        return instr

    def _invalidate(self) -> None:
        """Drop brain state (under self._lock): answers to requests already in flight are discarded."""
        self._tag += 1
        self.cache.clear()
        self.schedule.reset()

    # ---- status ---------------------------------------------------------------------------------
    def subscribe(self) -> queue.Queue[Snapshot]:
        """A status queue fed after every tick; a subscriber that falls 256 ticks behind loses the oldest."""
        q: queue.Queue[Snapshot] = queue.Queue(maxsize=256)
        with self._subs_lock:
            self._subs.append(q)
        return q

    def unsubscribe(self, q: queue.Queue[Snapshot]) -> None:
        with self._subs_lock:
            if q in self._subs:
                self._subs.remove(q)

    def _publish(self, snap: Snapshot) -> None:
        self.snapshot = snap
        with self._subs_lock:
            subs = list(self._subs)
        for q in subs:
            try:
                q.put_nowait(snap)
            except queue.Full:
                try:
                    q.get_nowait()
                    q.put_nowait(snap)
                except (queue.Empty, queue.Full):
                    pass

    def current_snapshot(self) -> Snapshot:
        """The last tick's snapshot with live connection/age fields."""
        snap = self.snapshot
        rec = self._latest
        age = -1.0
        if rec is not None:
            age = 0.0 if self.cfg.lockstep else time.monotonic() - rec.recv_mono
        with self._lock:
            instr = self._instr
        return Snapshot(**{**snap.__dict__, "sim_connected": self.sim.connected, "observation_age_s": age,
                           "instruction": instr.text, "instruction_id": instr.id,
                           "instruction_set_at": instr.set_at})

    # ---- the loop -------------------------------------------------------------------------------
    def _run(self) -> None:
        try:
            if self.cfg.lockstep:
                self._run_lockstep()
            else:
                self._run_realtime()
        except Exception:
            log.exception("control loop crashed")
            self._running = False

    def _run_realtime(self) -> None:
        """Event-driven on observation arrival, with a monotonic fallback.

        A tick is due one period after the last. It fires the moment a fresh observation arrives
        within [due - early, due + late], so the twist answers the newest scan at once and the tick
        follows the sensor's clock (see tick_wait for observations outside the window). With none by
        `due + late` (sim slow or gone) it fires anyway, the controller sees how old the last scan
        is, and the ticks stay on the monotonic grid.
        """
        period = self.cfg.period_s
        early, late = TICK_EARLY_FRAC * period, TICK_LATE_FRAC * period
        due = time.monotonic()
        while self._running:
            with self._wake:
                while self._running:
                    rec = self._latest
                    fresh = rec.recv_mono if rec is not None and rec.seq != self._last_ticked_seq else None
                    ema = self._obs_period_ema
                    same_rate = ema is not None and abs(ema - period) < 0.1 * period
                    wait = tick_wait(time.monotonic(), due, fresh, early, late, same_rate)
                    if wait <= 0:
                        break
                    self._wake.wait(wait)   # woken early by a new observation
            if not self._running:
                break
            t = time.monotonic()
            self._tick(t, rec)
            due = (t if fresh is not None else due) + period   # fallback ticks keep the grid
            if due < t:   # fell far behind (suspended?): resynchronise instead of bursting
                due = t + period

    def _run_lockstep(self) -> None:
        """One tick per new observation (or instruction change); idle without an instruction."""
        watchdog = self.cfg.lockstep_watchdog_s
        seen_gen: int | None = None
        while self._running:
            with self._wake:
                rec = self._latest
                if (rec is None or rec.seq == self._last_ticked_seq) and self._instr.gen == seen_gen:
                    self._wake.wait(watchdog)   # timeout with an instruction set = re-tick (lost observation)
                rec = self._latest
                gen, has_instr = self._instr.gen, bool(self._instr.text)
            if not self._running:
                break
            seen_gen = gen
            if rec is None or not self.sim.connected:
                continue
            if not has_instr and (self._last_sent is None or self._last_sent.is_zero):
                self._last_ticked_seq = rec.seq   # idle: nothing to send, the sim waits
                continue
            self._tick(rec.sim_time, rec)

    # ---- one tick -------------------------------------------------------------------------------
    def _clock_of(self, rec: ObsRecord) -> float:
        return rec.sim_time if self.cfg.lockstep else rec.recv_mono

    def _collect_brain(self, now: float) -> None:
        """Apply a finished brain request (called with self._lock held)."""
        fut = self._brain_future
        if fut is None or not fut.done():
            return
        self._brain_future = None
        try:
            res = fut.result()
        except Exception as err:  # the client never raises; be safe anyway
            res = BrainResult(-1, now, 0.0, False, reason="other", detail=str(err))
        self.schedule.finished(now, res.ok)
        if not res.ok:
            self._brain_failures += 1
            self._brain_error = res.detail or res.reason
            self.metrics.brain_failures.labels(res.reason).inc()
            log.debug("brain request failed: %s", res.detail)
            return
        self.metrics.brain_latency.observe(res.latency_s)
        self._brain_latency_ms = res.latency_s * 1000.0
        self._brain_model = res.model
        self._brain_error = ""
        if res.tag != self._tag:
            return   # answer to an old instruction or episode
        if res.chunk:
            self.cache.put_chunk(res.chunk, res.action_dt_s, now)
        elif res.action is not None:
            self.cache.put_single(res.action, now)

    def _maybe_request(self, now: float, rec: ObsRecord | None, instr: Instruction) -> None:
        """Start a brain request when one is due (called with self._lock held)."""
        if self.brain is None or not instr.text or rec is None or self._brain_future is not None:
            return
        if not self.schedule.due(now, self.cache.needs_refill(now, self.cfg.chunk_threshold)):
            return
        obs_age = now - self._clock_of(rec)
        frame_age = obs_age + max(0.0, rec.sim_time - rec.frame_stamp) if rec.frame_stamp else obs_age
        jpeg = jpeg_for_brain(rec.jpeg, self.cfg.jpeg_quality, self.cfg.reencode_jpeg) if rec.jpeg else None
        if jpeg is None or frame_age > self.cfg.max_image_age_s:
            reason = "no_frame" if jpeg is None else "stale_frame"
            self.metrics.brain_skipped.labels(reason).inc()
            self.schedule.started(now)
            self.schedule.finished(now, False)   # retry after the backoff
            return
        ctx = None
        if self.cfg.send_sensor_context:
            scan_age = obs_age + max(0.0, rec.sim_time - rec.scan.stamp)
            ctx = {"source": "laser_scan", "scan": rec.scan.summary(self.cfg.obstacle_distance_m, scan_age)}
            if rec.odom_v is not None and rec.odom_omega is not None:
                ctx["odom"] = {"v": rec.odom_v, "omega": rec.odom_omega}   # a policy's velocity state
        req = BrainRequest(self._tag, instr.text, jpeg, ctx, now)
        self.schedule.started(now)
        self._brain_requests += 1
        self.metrics.brain_requests.inc()
        assert self.brain is not None
        self._brain_future = self.brain.submit(req)

    def _tick(self, now: float, rec: ObsRecord | None) -> Decision:
        t0 = time.perf_counter()
        cfg = self.cfg
        if rec is not None and rec.episode_id != self._episode:
            if self._episode is not None:
                log.info("new episode %s: per-episode state reset", rec.episode_id)
            self._episode = rec.episode_id
            with self._lock:
                self._invalidate()
            self.controller.reset()
        with self._lock:
            instr = self._instr
            self._collect_brain(now)
            self._maybe_request(now, rec, instr)
            fut = self._brain_future
        if cfg.lockstep and fut is not None and not fut.done():
            # Lockstep: a due request is awaited so a run is reproducible.
            try:
                fut.result(timeout=cfg.brain_timeout_s + 5.0)
            except (concurrent.futures.TimeoutError, concurrent.futures.CancelledError):
                pass
        with self._lock:
            self._collect_brain(now)
            taken = self.cache.take(now) if instr.text else None
            queued = self.cache.queued()
        obs_age = math.inf if rec is None else now - self._clock_of(rec)
        scan_age = math.inf if rec is None else obs_age + max(0.0, rec.sim_time - rec.scan.stamp)
        if not self.sim.connected:
            obs_age = scan_age = math.inf   # the stream is down: whatever we saw last is stale

        def dark() -> bool:
            g = rec.grey_mean() if rec is not None else None
            return g is not None and g < cfg.dark_threshold

        inp = TickInput(now, bool(instr.text), rec.scan if rec else None, obs_age, scan_age,
                        taken[0] if taken else None, dark)
        d = self.controller.step(inp)
        if not instr.text and not cfg.stop_when_no_instruction:
            sent_ok = False   # leave the robot to others; the sim stops it after 0.5 s without twists
        else:
            sent_ok = self._send(d.cmd)
        t_sent = time.perf_counter()
        self._account(now, t0, t_sent, rec, d, taken, queued, instr, sent_ok)
        return d

    def _send(self, cmd: Cmd) -> bool:
        """Hand the twist to the sim. Lockstep waits for the ack (the sim steps inside the call);
        realtime does not: the call is started and its ack handled on arrival, so the tick never
        waits on the sim's scheduling. Twists stay in order: at most one realtime call is in flight."""
        lin, ang = (cmd.lin, cmd.ang) if cmd.finite else (0.0, 0.0)
        if not self.sim.connected:
            # Stream down: only try to stop the robot (briefly, so the tick never hangs on a dead sim).
            if (lin, ang) != (0.0, 0.0) or (self._last_sent is not None and self._last_sent.is_zero):
                return False
            return self._send_blocking(lin, ang, 0.05)
        if self.cfg.lockstep:
            return self._send_blocking(lin, ang, 10.0)
        self._await_twist_ack(REALTIME_TWIST_TIMEOUT_S)
        fut = self.sim.send_twist_async(lin, ang, timeout_s=REALTIME_TWIST_TIMEOUT_S)
        sent, started = Cmd(lin, ang), time.monotonic()
        fut.add_done_callback(lambda f: self._on_twist_ack(f, sent, started))
        self._twist_future = fut
        return True

    def _send_blocking(self, lin: float, ang: float, timeout_s: float) -> bool:
        self._await_twist_ack(timeout_s)
        try:
            self.sim.send_twist(lin, ang, timeout_s=timeout_s)
        except grpc.RpcError as err:
            self.metrics.twist_errors.inc()
            log.debug("SendTwist failed: %s", err.code())
            return False
        self._last_sent = Cmd(lin, ang)
        return True

    def _await_twist_ack(self, timeout_s: float) -> None:
        """Let the realtime twist still in flight (a slow sim) land first, so twists never overtake."""
        fut = self._twist_future
        if fut is not None and not fut.done():
            try:
                fut.result(timeout=timeout_s)
            except (grpc.RpcError, grpc.FutureTimeoutError, grpc.FutureCancelledError):
                pass

    def _on_twist_ack(self, fut: grpc.Future, sent: Cmd, started: float) -> None:
        err = None if fut.cancelled() else fut.exception()
        if fut.cancelled() or err is not None:
            self.metrics.twist_errors.inc()
            log.debug("SendTwist failed: %s", err.code() if isinstance(err, grpc.RpcError) else "cancelled")
            return
        self._last_sent = sent
        rtt = time.monotonic() - started
        self.metrics.twist_ack.observe(rtt)
        if self.record:
            self.twist_acks_s.append(rtt)

    def _account(self, now: float, t0: float, t_sent: float, rec: ObsRecord | None, d: Decision,
                 taken: tuple[Cmd, float] | None, queued: int, instr: Instruction, sent_ok: bool) -> None:
        m, cfg = self.metrics, self.cfg
        compute = t_sent - t0
        start_mono = time.monotonic() - (time.perf_counter() - t0)
        period_ms = 0.0
        if self._last_tick_start is not None:
            period = start_mono - self._last_tick_start
            period_ms = period * 1000.0
            if not cfg.lockstep:
                m.tick_period.observe(period)
                if period > 1.5 * cfg.period_s:
                    self._overruns += 1
                    m.tick_overruns.inc()
        self._last_tick_start = start_mono
        self._ticks += 1
        fresh = rec is not None and rec.seq != self._last_ticked_seq
        if rec is not None:
            self._last_ticked_seq = rec.seq
            if fresh and sent_ok and not cfg.lockstep:
                m.obs_to_twist.observe(time.monotonic() - rec.recv_mono)
        m.tick_compute.observe(compute)
        m.decisions.labels(d.source.value).inc()
        if d.intervention:
            m.safety.labels(d.intervention).inc()
        age = taken[1] if taken and d.source in (Source.BRAIN, Source.SAFETY_SLOWDOWN) else -1.0
        m.action_age.set(age)
        m.queued_actions.set(queued)
        obs_age = -1.0 if rec is None else (0.0 if cfg.lockstep else time.monotonic() - rec.recv_mono)
        m.obs_age.set(obs_age)
        scan = rec.scan if rec else None
        if scan is not None:
            m.front_clearance.set(scan.front_min)
        if self.record and rec is not None:
            self.records.append(TickRecord(start_mono, rec.seq, rec.recv_mono, time.monotonic(), compute,
                                           d.source.value, fresh, rec.scan if len(self.records) < 2000 else None))
        self._publish(Snapshot(
            instruction=instr.text, instruction_id=instr.id, instruction_set_at=instr.set_at,
            lin=d.cmd.lin, ang=d.cmd.ang, source=d.source.value, reason=d.reason,
            brain_latency_ms=self._brain_latency_ms, brain_action_age_s=age, last_brain_error=self._brain_error,
            front_min=scan.front_min if scan else math.inf, left_min=scan.left_min if scan else math.inf,
            right_min=scan.right_min if scan else math.inf, global_min=scan.global_min if scan else math.inf,
            obstacle_front=bool(scan and scan.front_min < cfg.obstacle_distance_m),
            control_hz=cfg.control_hz, last_period_ms=period_ms, last_compute_ms=compute * 1000.0,
            overruns=self._overruns, ticks=self._ticks, sim_connected=self.sim.connected,
            observation_age_s=obs_age, episode_id=rec.episode_id if rec else "",
            sim_time=rec.sim_time if rec else 0.0, brain_model=self._brain_model, queued_actions=queued,
            brain_requests=self._brain_requests, brain_failures=self._brain_failures, lockstep=cfg.lockstep,
            safety_scale=d.safety.scale if d.safety else 1.0))

