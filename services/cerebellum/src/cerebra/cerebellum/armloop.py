"""The arm's control loop: the same priorities as the mobile base's, on the arm's spec.

No instruction -> hold (the zero action); a table contact -> back off; no fresh brain action ->
hold (watchdog); else the brain's action through the hard safety layer (armsafety.py), which it
cannot override. Brain chunks are played one per tick by the shared coordinator; the tick rate,
sizes and names are the sim's RobotSpec's.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import grpc

from cerebra.v1 import sim_pb2

from .actions import Vec
from .armbrain import ArmRequests, vector_parser
from .armlink import ArmLink, ArmRecord
from .armsafety import (
    ARM_INTERVENTIONS,
    EEF_NAMES,
    NONFINITE,
    ORIENTATION,
    QUAT_NAMES,
    RECOVER,
    TABLE_CONTACT,
    TABLE_HEIGHT,
    WATCHDOG,
    WORKSPACE,
    ArmLimits,
    Guarded,
    GuardInput,
    GuardState,
    SceneError,
    arm_limits,
    check_action_names,
    guard,
)
from .armscene import scene_from_arena
from .clock import make_scheduler
from .control import Source
from .coordinator import BrainCoordinator, BrainStep
from .embodiment import CerebellumEmbodiment
from .frames import frame_wait
from .inputs import LoopInputs
from .loopbase import LoopBase
from .metrics import Metrics
from .robotspec import ARM_KIND, RobotSpec
from .settings import CerebellumSettings
from .simlink import TwistSender
from .status import Snapshot, StatusHub

log = logging.getLogger("cerebra.cerebellum.arm")
SCENE_TIMEOUT_S = 2.0   # one GetArena at a new episode (the loop holds the arm until it has the scene)


@dataclass(frozen=True)
class ArmTick:
    """Per-tick timing for benchmarks (kept only when `record` is on)."""

    start: float        # time.monotonic() at the tick's start
    obs_seq: int
    obs_recv: float
    sent: float         # time.monotonic() once the action was handed over
    source: str
    fresh: bool         # the observation was not ticked on before
    compute_s: float    # the tick's own time, up to the hand-over


def decision_source(has_instruction: bool, g: Guarded) -> Source:
    """The DecisionSource a tick reports: stop (no instruction), hard_avoid (table back-off),
    fallback (no usable brain action: hold), safety_slowdown (motion removed at the envelope), brain."""
    if not has_instruction:
        return Source.STOP
    if TABLE_CONTACT in g.kinds:
        return Source.HARD_AVOID
    if WATCHDOG in g.kinds or NONFINITE in g.kinds:
        return Source.FALLBACK
    if any(k in g.kinds for k in (WORKSPACE, TABLE_HEIGHT, ORIENTATION, RECOVER)):
        return Source.SAFETY_SLOWDOWN
    return Source.BRAIN


class ArmLoop(LoopBase[ArmRecord, Vec]):
    def __init__(self, cfg: CerebellumSettings, spec: RobotSpec, metrics: Metrics | None = None,
                 record: bool = False, on_death: Callable[[], None] | None = None):
        metrics = metrics or Metrics()
        metrics.start_arm()
        inputs: LoopInputs[ArmRecord] = LoopInputs()
        scheduler = make_scheduler(cfg, spec.control_period_s, steady=True)
        brain: BrainCoordinator[ArmRecord, Vec] = BrainCoordinator(
            cfg, metrics, scheduler.clock_of, ArmRequests(spec), vector_parser(spec.action_dim),
            tick_s=spec.control_period_s, frame_wait_s=frame_wait(cfg.frames_on_demand, spec.control_period_s))
        sim = ArmLink(cfg.sim_addr, inputs.on_obs, self._on_sim_state, on_demand=cfg.frames_on_demand)
        zero = Vec.zeros(spec.action_dim)
        twist = TwistSender(sim, metrics, scheduler.assume_stopped, zero, record_acks=record)
        status = StatusHub(Snapshot(control_hz=spec.control_hz, lockstep=scheduler.lockstep, robot_kind=spec.kind,
                                    interventions=dict.fromkeys(ARM_INTERVENTIONS, 0)), cfg.max_watchers)
        super().__init__(cfg, metrics, inputs, scheduler, brain, sim, twist, status, on_death)
        self.spec, self.link = spec, sim
        # The scene at start-up (SceneError, a ValueError, when it cannot be guarded: a start-up error).
        check_action_names(spec.action_names)
        arena = sim.arena(cfg.robot_spec_wait_s, wait=True)
        self.limits: ArmLimits = self._limits_for(arena)
        self._scene_episode = arena.episode_id
        self.guard_state = GuardState(self.limits.zero)
        self.interventions = dict.fromkeys(ARM_INTERVENTIONS, 0)
        self.record = record
        self.records: list[ArmTick] = []

    def _limits_for(self, arena: sim_pb2.Arena) -> ArmLimits:
        spec = self.spec
        return arm_limits(spec.action_names, spec.action_low, spec.action_high, scene_from_arena(arena))

    def new_episode(self) -> None:
        self.guard_state = GuardState(self.limits.zero)

    def _scene_ready(self, rec: ArmRecord | None) -> bool:
        """The limits follow the episode's scene: a new episode reads it once (GetArena). False while the
        scene of the latest observation's episode is unknown (the tick then holds)."""
        if rec is None or rec.episode_id == self._scene_episode:
            return True
        try:
            arena = self.link.arena(SCENE_TIMEOUT_S)
            if arena.episode_id != rec.episode_id:
                return False     # the sim has moved on already: the next observation tells
            self.limits = self._limits_for(arena)
        except grpc.RpcError as err:
            log.warning("no scene for episode %s yet: %s", rec.episode_id, err)
            return False
        except SceneError as err:
            log.error("episode %s: %s; holding the arm", rec.episode_id, err)
            return False
        self._scene_episode = rec.episode_id
        self.guard_state = GuardState(self.limits.zero)
        return True

    # ---- one tick -------------------------------------------------------------------------------
    def tick(self, now: float, rec: ArmRecord | None) -> Guarded:
        t0, start_mono = time.perf_counter(), time.monotonic()
        self.check_episode(rec)
        scene_ok = self._scene_ready(rec)
        step = self.track_task(now, self.brain.step(now, rec, self.scheduler.await_brain), rec)
        has_instr = bool(step.instruction.text)
        obs_age = math.inf if rec is None or not self.sim.connected else now - self.scheduler.clock_of(rec)
        fresh_obs = obs_age <= self.cfg.obs_timeout_s and scene_ok
        eef = rec.state_of(EEF_NAMES) if rec is not None and fresh_obs else None
        quat = rec.state_of(QUAT_NAMES) if rec is not None and fresh_obs else None
        proposal = step.taken[0].values if has_instr and step.taken else None
        contact = bool(rec.table_contacts) if rec is not None and fresh_obs else False
        g = guard(GuardInput(proposal, (eef[0], eef[1], eef[2]) if eef else None, contact,
                             (quat[0], quat[1], quat[2], quat[3]) if quat else None), self.guard_state, self.limits)
        if not has_instr and not contact and self.guard_state.backoff_left == 0:
            g = Guarded(self.limits.zero, (), GuardState(self.limits.zero))   # idle: hold, nothing to count
        self.ask_frames(now, rec)
        sent_ok = self.twist.send(Vec(g.action), self.scheduler.twist_wait_s)
        if sent_ok:
            self.guard_state = g.state
        source = Source.STOP if not sent_ok else decision_source(has_instr, g)
        self.last_source = source.value
        self._account(t0, start_mono, rec, g, step, source, sent_ok)
        return g

    def _account(self, t0: float, start_mono: float, rec: ArmRecord | None, g: Guarded,
                 step: BrainStep[Vec], source: Source, sent_ok: bool) -> None:
        m, count = self.metrics, self.tick_count
        compute = time.perf_counter() - t0
        timing = count.account(start_mono, compute, rec, sent_ok)
        period_ms = timing.period_ms
        if rec is not None and self.record:
            self.records.append(ArmTick(start_mono, rec.seq, rec.recv_mono, time.monotonic(), source.value,
                                        timing.fresh, compute))
        m.decisions.labels(source.value).inc()
        for kind in g.kinds:
            self.interventions[kind] += 1
            m.arm_interventions.labels(kind).inc()
        age = step.taken[1] if step.taken and source is not Source.FALLBACK else -1.0
        m.action_age.set(age)
        m.queued_actions.set(step.queued)
        obs_age = -1.0 if rec is None else self.scheduler.observation_age(rec)
        m.obs_age.set(obs_age)
        b, instr = self.brain.stats, step.instruction
        self.status.publish(Snapshot(
            instruction=instr.text, instruction_id=instr.id, instruction_set_at=instr.set_at, source=source.value,
            reason=",".join(g.kinds), brain_latency_ms=b.latency_ms, brain_action_age_s=age,
            last_brain_error=b.error, control_hz=self.spec.control_hz, last_period_ms=period_ms,
            last_compute_ms=compute * 1000.0, ticks=count.ticks, overruns=count.overruns, sim_connected=self.sim.connected,
            observation_age_s=obs_age, episode_id=rec.episode_id if rec else "", sim_time=rec.sim_time if rec else 0.0,
            brain_model=b.model, queued_actions=step.queued, brain_requests=b.requests, brain_failures=b.failures,
            lockstep=self.scheduler.lockstep, brain_outcomes=dict(b.outcomes), robot_kind=self.spec.kind,
            last_action=g.action, interventions=dict(self.interventions),
            state_names=rec.state_names if rec else (), state=rec.state if rec else (), task=self.tasks.current))


def _build(cfg: CerebellumSettings, spec: RobotSpec, metrics: Metrics,
           on_death: Callable[[], None] | None) -> ArmLoop:
    return ArmLoop(cfg, spec, metrics, on_death=on_death)


PANDA = CerebellumEmbodiment(kind=ARM_KIND, build_loop=_build)
