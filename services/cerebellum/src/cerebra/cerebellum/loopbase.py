"""What every robot's control loop shares: lifecycle, instruction, episodes and status.

A loop (CerebellumLoop for the mobile base, ArmLoop for the arm) supplies its parts and `tick`;
the scheduler (clock.py) calls `tick` on its clock.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from dataclasses import replace
from typing import Any, Self

from .clock import Scheduler
from .coordinator import BrainCoordinator, BrainDebug, BrainStep
from .frames import FrameDemand, lead_s
from .inputs import Instruction, LoopInputs, Timed
from .metrics import Metrics
from .settings import CerebellumSettings
from .simlink import Command, SimLink, TwistSender
from .status import Snapshot, StatusHub
from .successcheck import SuccessCheck, sim_success_check
from .tasks import STOPPED, Task, TaskBook, TickFacts
from .taskstore import TaskStore
from .tickcount import TickCount

log = logging.getLogger("cerebra.cerebellum.loop")


class LoopBase[R: Timed, C: Command]:
    def __init__(self, cfg: CerebellumSettings, metrics: Metrics, inputs: LoopInputs[R], scheduler: Scheduler,
                 brain: BrainCoordinator[R, Any], sim: SimLink[R, C], twist: TwistSender[C], status: StatusHub,
                 on_death: Callable[[], None] | None) -> None:
        """`on_death` is called from the loop thread when the loop ends without being stopped."""
        self.cfg, self.metrics, self.inputs, self.scheduler = cfg, metrics, inputs, scheduler
        self.brain, self.sim, self.twist, self.status = brain, sim, twist, status
        self._on_death = on_death
        self._episode: str | None = None
        self.frame_demand = FrameDemand()
        self.frame_lead_s = lead_s(scheduler.lockstep, brain.cache.tick_s, cfg.max_image_age_s)
        self._lead_takes = max(0, round(self.frame_lead_s / brain.cache.tick_s) - 1)   # ticks before then
        self.tick_count: TickCount[R] = TickCount(metrics, scheduler, inputs, brain.cache.tick_s)
        self._thread = threading.Thread(target=self._run, name="control-loop", daemon=True)
        self.task_store = TaskStore(cfg.task_state_file) if cfg.task_state_file else None
        self.tasks = TaskBook(cfg.task_history, self._on_task_change)
        self.last_source = ""
        self.success_check: SuccessCheck | None = sim_success_check(cfg.sim_addr) \
            if cfg.task_success_check == "sim" else None
        if self.task_store is not None:
            lost = self.tasks.restore(self.task_store.load(), time.time())
            if lost is not None:
                log.warning("task %s (%r) was running when the cerebellum stopped: ended interrupted", lost.id, lost.text)

    # ---- lifecycle -------------------------------------------------------------------------------
    def start(self) -> Self:
        self.inputs.running = True
        self.brain.start()
        self.sim.start()
        if self.success_check is not None:
            self.success_check.start()
        self._thread.start()
        return self

    def stop(self, send_stop: bool = True) -> None:
        """Stop ticking, then (if asked) send the robot its zero command (a stop twist; the arm's
        zero action, which holds the pose)."""
        self.inputs.stop()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(self.scheduler.join_timeout_s)
        if send_stop:
            self.twist.send_final_stop()
        self.sim.close()
        self.brain.close()
        if self.success_check is not None:
            self.success_check.stop()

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

    def tick(self, now: float, rec: R | None) -> object:
        raise NotImplementedError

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

    def set_instruction(self, text: str, ident: str = "", time_limit_s: float = 0.0) -> Instruction:
        """New instruction: cached brain actions dropped at once, next brain request due now; a new task
        (the current one, if any, ends cancelled, superseded), or with empty text the task cancelled."""
        instr = self.brain.set_instruction(text, ident)
        if instr.text:
            self.tasks.start(instr.id, instr.text, time_limit_s or self.cfg.task_time_limit_s, instr.set_at)
        else:
            self.tasks.cancel(STOPPED, time.time())
        self.metrics.instruction_active.set(1 if instr.text else 0)
        self.inputs.notify()
        return instr

    def clear_instruction(self) -> Instruction:
        return self.set_instruction("")

    # ---- tasks ----------------------------------------------------------------------------------
    def track_task(self, now: float, step: BrainStep[Any], rec: R | None,
                   xy: tuple[float, float] | None = None) -> BrainStep[Any]:
        """Tick the task of the step's instruction (before the controller decides). A task that ends
        on this tick (the brain's done, the embodiment's success check, the time limit) clears the
        instruction, and the step comes back without it: the robot stops on this very tick."""
        instr = step.instruction
        if not instr.text:
            return step
        done, progress = self.brain.task_signal(instr)
        check = self.success_check
        success = check.success(rec.episode_id) if check is not None and rec is not None else None
        facts = TickFacts(now, time.time(), self.last_source, xy, done, progress, success)
        task = self.tasks.tick(instr.id, facts)
        cur = self.tasks.current
        self.metrics.task_elapsed.set(cur.elapsed_s if cur is not None and cur.active else 0.0)
        if task is None:
            return step
        log.info("task %s %s: %s (%.1f s, %.2f m)", task.id, task.state, task.reason, task.elapsed_s, task.distance_m)
        cleared = self.brain.end_instruction(instr)
        if cleared is not None:
            self.metrics.instruction_active.set(0)
        return BrainStep(cleared or Instruction(gen=instr.gen + 1), None, 0)

    def _on_task_change(self, book: TaskBook, task: Task) -> None:
        """After a task starts or ends: metrics, and the state file."""
        if not task.active:
            self.metrics.tasks.labels(task.state).inc()
            self.metrics.task_duration.labels(task.state).observe(task.elapsed_s)
            self.metrics.task_elapsed.set(0.0)
        cur = book.current
        self.metrics.task_active.set(1 if cur is not None and cur.active else 0)
        if self.task_store is not None:
            self.task_store.save_latest(lambda: list(reversed(book.recent())))

    def check_episode(self, rec: R | None) -> None:
        """On a new episode's first observation: the brain's and the loop's per-episode state reset."""
        if rec is None or rec.episode_id == self._episode:
            return
        if self._episode is not None:
            log.info("new episode %s: per-episode state reset", rec.episode_id)
        self._episode = rec.episode_id
        self.brain.new_episode()
        self.new_episode()

    def new_episode(self) -> None:
        """The loop's own per-episode state reset (none by default)."""

    def ask_frames(self, now: float, rec: R | None) -> None:
        """Frames on demand: when a brain request may fall due by the next observation (or one waits
        for its frame), ask the sim for the frames of its next step, before this tick's command steps
        a lockstep sim. Otherwise the loop runs on state and scan alone."""
        if not self.sim.on_demand or rec is None:
            return
        due = self.brain.frame_due(now + self.frame_lead_s, self._lead_takes)
        if self.frame_demand.should_ask(rec.seq, due, self.brain.waiting_for_frame, self.sim.frame_seq,
                                        self.brain.answered):
            self.sim.request_frames(wait=self.scheduler.lockstep)

    # ---- status ---------------------------------------------------------------------------------
    def current_snapshot(self) -> Snapshot:
        """The last tick's snapshot with live fields: connection, the latest observation's age and
        episode (so a client can tell the cerebellum has seen a Reset), the instruction."""
        snap, rec = self.status.latest, self.inputs.latest
        age = -1.0 if rec is None else self.scheduler.observation_age(rec)
        instr = self.brain.instruction
        return replace(snap, sim_connected=self.sim.connected, observation_age_s=age,
                       episode_id=rec.episode_id if rec is not None else snap.episode_id,
                       instruction=instr.text, instruction_id=instr.id, instruction_set_at=instr.set_at,
                       task=self.tasks.current)

    def brain_debug(self) -> BrainDebug:
        """The latest brain `debug` of this episode; with none, the latest observation's episode and sim
        time (an idle lockstep loop has not ticked on a new episode yet, so its episode decides)."""
        dbg, rec = self.brain.debug, self.inputs.latest
        if rec is None or (dbg.json and dbg.episode_id == rec.episode_id):
            return dbg
        return BrainDebug("", rec.episode_id, rec.sim_time)
