"""The control loop: wires the sim link, the scheduler, the brain coordinator, the pure controller,
the twist sender, the tick recorder and the status hub together.
"""

from __future__ import annotations

import gc
import logging
import math
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import replace

from .clock import make_scheduler
from .control import Controller, Decision, TickInput
from .coordinator import BrainCoordinator, BrainDebug
from .inputs import Instruction, LoopInputs
from .metrics import Metrics
from .settings import CerebellumSettings
from .simlink import ObsRecord, SimLink, TwistSender
from .status import Snapshot, StatusHub
from .telemetry import TickOutcome, TickRecorder

log = logging.getLogger("cerebra.cerebellum.loop")


def tune_interpreter() -> None:
    """Interpreter settings for a steady realtime loop, called once everything is imported and started.

    Short GIL slices (0.5 ms, not 5 ms) so the tick thread wakes on time while the stream and brain
    threads work; and everything alive after start-up frozen out of the cyclic GC, so an occasional
    full collection walks only what the loop made since, not every module, not for milliseconds.
    """
    sys.setswitchinterval(0.0005)
    gc.collect()
    gc.freeze()


class CerebellumLoop:
    def __init__(self, cfg: CerebellumSettings, metrics: Metrics | None = None, record: bool = False,
                 on_death: Callable[[], None] | None = None):
        """`on_death` is called from the loop thread when the loop ends without being stopped."""
        self.cfg = cfg
        self.metrics = metrics or Metrics()
        self.inputs = LoopInputs()
        self.scheduler = make_scheduler(cfg)
        self.controller = Controller(cfg)
        self.brain = BrainCoordinator(cfg, self.metrics, self.scheduler.clock_of)
        self.sim = SimLink(cfg.sim_addr, self.inputs.on_obs, self._on_sim_state, cfg.front_sector_deg,
                           cfg.side_sector_deg)
        self.twist = TwistSender(self.sim, self.metrics, self.scheduler.assume_stopped, record_acks=record)
        self.recorder = TickRecorder(cfg, self.metrics, self.scheduler, self.inputs, record)
        self.status = StatusHub(Snapshot(control_hz=cfg.control_hz, lockstep=self.scheduler.lockstep), cfg.max_watchers)
        self._on_death = on_death
        self._episode: str | None = None
        self._thread = threading.Thread(target=self._run, name="control-loop", daemon=True)

    # ---- lifecycle -------------------------------------------------------------------------------
    def start(self) -> CerebellumLoop:
        self.inputs.running = True
        self.brain.start()
        self.sim.start()
        self._thread.start()
        return self

    def stop(self, send_stop: bool = True) -> None:
        """Stop ticking, then (if asked) send the robot a stop twist."""
        self.inputs.stop()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(self.scheduler.join_timeout_s)
        if send_stop:
            self.twist.send_final_stop()
        self.sim.close()
        self.brain.close()

    @property
    def running(self) -> bool:
        return self.inputs.running and self._thread.is_alive()

    def _run(self) -> None:
        try:
            self.scheduler.run(self)
        except Exception:
            log.exception("control loop crashed")
        finally:
            died = self.inputs.running   # still meant to run: nobody called stop()
            self.inputs.running = False
            if died and self._on_death is not None:
                self._on_death()

    # ---- what the scheduler asks -----------------------------------------------------------------
    def instruction(self) -> Instruction:
        return self.brain.instruction

    def sim_connected(self) -> bool:
        return self.sim.connected

    def robot_stopped(self) -> bool:
        last = self.twist.last_sent
        return last is None or last.is_zero

    # ---- inputs ---------------------------------------------------------------------------------
    def _on_sim_state(self, up: bool) -> None:
        self.metrics.sim_connected.set(1 if up else 0)
        if up:
            self.metrics.sim_reconnects.inc()
        self.inputs.notify()

    def set_instruction(self, text: str, ident: str = "") -> Instruction:
        """New instruction: cached brain actions dropped at once, next brain request due now."""
        instr = self.brain.set_instruction(text, ident)
        self.metrics.instruction_active.set(1 if instr.text else 0)
        self.inputs.notify()
        return instr

    def clear_instruction(self) -> Instruction:
        return self.set_instruction("")

    # ---- status ---------------------------------------------------------------------------------
    def current_snapshot(self) -> Snapshot:
        """The last tick's snapshot with live fields: connection, the latest observation's age and
        episode (so a client can tell the cerebellum has seen a Reset), the instruction."""
        snap, rec = self.status.latest, self.inputs.latest
        age = -1.0 if rec is None else self.scheduler.observation_age(rec)
        instr = self.brain.instruction
        return replace(snap, sim_connected=self.sim.connected, observation_age_s=age,
                       episode_id=rec.episode_id if rec is not None else snap.episode_id,
                       instruction=instr.text, instruction_id=instr.id, instruction_set_at=instr.set_at)

    def brain_debug(self) -> BrainDebug:
        """The latest brain `debug` of this episode; with none, the latest observation's episode and sim
        time (an idle lockstep loop has not ticked on a new episode yet, so its episode decides)."""
        dbg, rec = self.brain.debug, self.inputs.latest
        if rec is None or (dbg.json and dbg.episode_id == rec.episode_id):
            return dbg
        return BrainDebug("", rec.episode_id, rec.sim_time)

    # ---- one tick -------------------------------------------------------------------------------
    def tick(self, now: float, rec: ObsRecord | None) -> Decision:
        t0 = time.perf_counter()
        cfg = self.cfg
        if rec is not None and rec.episode_id != self._episode:
            if self._episode is not None:
                log.info("new episode %s: per-episode state reset", rec.episode_id)
            self._episode = rec.episode_id
            self.brain.new_episode()
            self.controller.reset()
        step = self.brain.step(now, rec, self.scheduler.await_brain)
        obs_age = math.inf if rec is None else now - self.scheduler.clock_of(rec)
        scan_age = math.inf if rec is None else obs_age + max(0.0, rec.sim_time - rec.scan.stamp)
        if not self.sim.connected:
            obs_age = scan_age = math.inf   # the stream is down: whatever we saw last is stale

        def dark() -> bool:
            g = rec.grey_mean() if rec is not None else None
            return g is not None and g < cfg.dark_threshold

        has_instr = bool(step.instruction.text)
        inp = TickInput(now, has_instr, rec.scan if rec else None, obs_age, scan_age,
                        step.taken[0] if step.taken else None, dark, rec.pose if rec else None)
        d = self.controller.step(inp)
        # Without an instruction and stop_when_no_instruction off, the robot is left to others
        # (the sim stops it after 0.5 s without twists).
        sent_ok = (has_instr or cfg.stop_when_no_instruction) and self.twist.send(d.cmd, self.scheduler.twist_wait_s)
        out = TickOutcome(now, t0, time.perf_counter(), rec, d, step, sent_ok)
        self.status.publish(self.recorder.account(out, self.brain.stats, self.sim.connected))
        return d
