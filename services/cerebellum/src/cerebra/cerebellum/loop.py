"""The mobile base's control loop: wires the sim link, the scheduler, the brain coordinator, the pure
controller, the twist sender, the tick recorder and the status hub together (the lifecycle,
instruction and status parts every loop shares are LoopBase's).
"""

from __future__ import annotations

import gc
import logging
import math
import sys
import time
from collections.abc import Callable
from dataclasses import replace

from .actions import ZERO, Cmd
from .brain import parse_act_response
from .clock import make_scheduler
from .control import Controller, Decision, TickInput
from .coordinator import BrainCoordinator
from .embodiment import CerebellumEmbodiment
from .frames import frame_wait
from .inputs import LoopInputs
from .loopbase import LoopBase
from .metrics import Metrics
from .navbrain import NavRequests
from .robotspec import MOBILE_BASE_KIND, RobotSpec
from .settings import CerebellumSettings
from .simlink import MobileLink, ObsRecord, TwistSender
from .status import Snapshot, StatusHub
from .telemetry import TickOutcome, TickRecorder

log = logging.getLogger("cerebra.cerebellum.loop")
# At rest by odometry (docs/CONTRACTS.md: |v| < 0.02 m/s and |omega| < 0.05 rad/s).
REST_V, REST_OMEGA = 0.02, 0.05


def tune_interpreter() -> None:
    """Interpreter settings for a steady realtime loop, called once everything is imported and started.

    Short GIL slices (0.5 ms, not 5 ms) so the tick thread wakes on time while the stream and brain
    threads work; and everything alive after start-up frozen out of the cyclic GC, so an occasional
    full collection walks only what the loop made since, not every module, not for milliseconds.
    """
    sys.setswitchinterval(0.0005)
    gc.collect()
    gc.freeze()


class CerebellumLoop(LoopBase[ObsRecord, Cmd]):
    """The mobile base's loop: scan-based safety, twists."""

    def __init__(self, cfg: CerebellumSettings, metrics: Metrics | None = None, record: bool = False,
                 on_death: Callable[[], None] | None = None):
        """`on_death` is called from the loop thread when the loop ends without being stopped."""
        metrics = metrics or Metrics()
        inputs: LoopInputs[ObsRecord] = LoopInputs()
        scheduler = make_scheduler(cfg)
        # Frames on demand need a brain: without one the fallback's dark-image test looks at every frame.
        on_demand = cfg.frames_on_demand and bool(cfg.brain_url)
        brain: BrainCoordinator[ObsRecord, Cmd] = BrainCoordinator(
            cfg, metrics, scheduler.clock_of, NavRequests(cfg), parse_act_response,
            frame_wait_s=frame_wait(on_demand, cfg.period_s))
        sim = MobileLink(cfg.sim_addr, inputs.on_obs, self._on_sim_state, cfg.front_sector_deg, cfg.side_sector_deg,
                      on_demand=on_demand)
        twist = TwistSender(sim, metrics, scheduler.assume_stopped, ZERO, record_acks=record)
        status = StatusHub(Snapshot(control_hz=cfg.control_hz, lockstep=scheduler.lockstep), cfg.max_watchers)
        super().__init__(cfg, metrics, inputs, scheduler, brain, sim, twist, status, on_death)
        self.controller = Controller(cfg)
        self.recorder = TickRecorder(cfg, metrics, scheduler, inputs, self.tick_count, record)

    def new_episode(self) -> None:
        self.controller.reset()

    def robot_stopped(self) -> bool:
        """The last twist was zero and the odometry says the base is at rest: until then a lockstep loop
        without an instruction (after Stop, or a task that ended while driving) keeps sending stop twists,
        so the sim steps the robot to rest instead of idling with it still moving."""
        rec = self.inputs.latest
        moving = rec is not None and rec.odom_v is not None and rec.odom_omega is not None and (
            not abs(rec.odom_v) < REST_V or not abs(rec.odom_omega) < REST_OMEGA)
        return super().robot_stopped() and not moving

    # ---- one tick -------------------------------------------------------------------------------
    def tick(self, now: float, rec: ObsRecord | None) -> Decision:
        t0 = time.perf_counter()
        cfg = self.cfg
        self.check_episode(rec)
        step = self.brain.step(now, rec, self.scheduler.await_brain)
        pose = rec.pose if rec is not None else None
        step = self.track_task(now, step, rec, (pose.x, pose.y) if pose is not None and pose.finite else None)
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
        self.last_source = d.source.value
        self.ask_frames(now, rec)
        # Without an instruction and stop_when_no_instruction off, the robot is left to others
        # (the sim stops it after 0.5 s without twists).
        sent_ok = (has_instr or cfg.stop_when_no_instruction) and self.twist.send(d.cmd, self.scheduler.twist_wait_s)
        out = TickOutcome(now, t0, time.perf_counter(), rec, d, step, sent_ok)
        # sim_connected: the stream is up and the twists land (a sim that takes no twists is not reached).
        snap = self.recorder.account(out, self.brain.stats, self.sim.connected and not self.twist.failing)
        self.status.publish(replace(snap, task=self.tasks.current))
        return d


def _build(cfg: CerebellumSettings, spec: RobotSpec, metrics: Metrics,
           on_death: Callable[[], None] | None) -> CerebellumLoop:
    return CerebellumLoop(cfg, metrics, on_death=on_death)   # the base's facts: the settings (MOBILE_BASE)


MOBILE = CerebellumEmbodiment(kind=MOBILE_BASE_KIND, build_loop=_build)
