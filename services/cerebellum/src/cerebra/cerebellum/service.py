"""The Cerebellum gRPC service for the gateway: instruction in, status out."""

from __future__ import annotations

import math
import queue
import time
from typing import Any

import grpc

from cerebra.common.sources import SOURCE_NAMES, source_value
from cerebra.common.text import check_id, check_text
from cerebra.v1 import cerebellum_pb2, cerebellum_pb2_grpc, sim_pb2

from .loopbase import LoopBase
from .scan import LidarReading
from .status import Snapshot, WatcherLimitError
from .tasks import STATES, Task

SERVICE_NAME = "cerebra.v1.Cerebellum"

_SOURCES = {name: source_value(name) for name in SOURCE_NAMES}
# tasks.STATES in the proto's order: TASK_ACCEPTED = 1 ... TASK_INTERRUPTED = 6.
_TASK_STATES = {name: i + 1 for i, name in enumerate(STATES)}
MAX_TIME_LIMIT_S = 86400.0


def task_proto(t: Task) -> cerebellum_pb2.Task:
    return cerebellum_pb2.Task(
        id=t.id, text=t.text, state=_TASK_STATES[t.state], reason=t.reason, done_by=t.done_by,  # type: ignore[arg-type]
        accepted_at=t.accepted_at, started_at=t.started_at, ended_at=t.ended_at, elapsed_s=t.elapsed_s,
        time_limit_s=t.time_limit_s,
        feedback=cerebellum_pb2.TaskFeedback(
            source=_SOURCES.get(t.source, cerebellum_pb2.DECISION_SOURCE_UNSPECIFIED),  # type: ignore[arg-type]
            distance_m=t.distance_m, brain_progress=t.brain_progress, ticks=t.ticks))


def lidar_proto(r: LidarReading) -> cerebellum_pb2.LidarMinima:
    """Unset fields = no reading (the proto's optional fields)."""
    return cerebellum_pb2.LidarMinima(front_min_m=r.front_m, left_min_m=r.left_m, right_min_m=r.right_m,
                                      global_min_m=r.global_m, obstacle_front=r.obstacle_front)


def status_proto(s: Snapshot) -> cerebellum_pb2.Status:
    return cerebellum_pb2.Status(
        instruction=s.instruction, instruction_id=s.instruction_id, instruction_set_at=s.instruction_set_at,
        last_twist=sim_pb2.Twist(linear_x=s.lin, angular_z=s.ang),
        source=_SOURCES.get(s.source, cerebellum_pb2.DECISION_SOURCE_UNSPECIFIED),  # type: ignore[arg-type]
        brain_latency_ms=s.brain_latency_ms, brain_action_age_s=s.brain_action_age_s,
        last_brain_error=s.last_brain_error, lidar=lidar_proto(s.lidar),
        loop=cerebellum_pb2.LoopTiming(control_hz=s.control_hz, last_period_ms=s.last_period_ms,
                                       last_compute_ms=s.last_compute_ms, overruns=s.overruns, ticks=s.ticks),
        sim_connected=s.sim_connected, observation_age_s=s.observation_age_s, episode_id=s.episode_id,
        sim_time=s.sim_time, brain_model=s.brain_model, queued_actions=s.queued_actions,
        brain_requests=s.brain_requests, brain_failures=s.brain_failures, lockstep=s.lockstep,
        brain_outcomes=s.brain_outcomes, robot_kind=s.robot_kind, last_action=list(s.last_action),
        interventions=s.interventions, state=sim_pb2.StateVector(names=list(s.state_names), values=list(s.state)),
        task=task_proto(s.task) if s.task is not None else None)


class CerebellumServicer(cerebellum_pb2_grpc.CerebellumServicer):
    def __init__(self, loop: LoopBase[Any, Any]):
        self.loop = loop

    def SetInstruction(self, request, context):  # noqa: N802 (gRPC method names)
        try:   # the gateway's rule (cerebra.common.text): 1-500 characters of one line, an id of 1-64 [A-Za-z0-9_.:-]
            text, ident = check_text(request.text), check_id(request.id)
        except ValueError as err:
            context.abort(grpc.StatusCode.INVALID_ARGUMENT, f"instruction {err}")
        limit = request.time_limit_s
        if not math.isfinite(limit) or limit < 0 or limit > MAX_TIME_LIMIT_S:
            context.abort(grpc.StatusCode.INVALID_ARGUMENT,
                          f"time_limit_s must be a number from 0 to {MAX_TIME_LIMIT_S:g} (0 = the default)")
        instr = self.loop.set_instruction(text, ident, limit)
        task = self.loop.tasks.get(instr.id)
        return cerebellum_pb2.InstructionAck(id=instr.id, text=instr.text, accepted_at=instr.set_at,
                                             task=task_proto(task) if task is not None else None)

    def Stop(self, request, context):  # noqa: N802
        before = self.loop.tasks.current
        self.loop.clear_instruction()
        task = self.loop.tasks.get(before.id) if before is not None and before.active else None
        return cerebellum_pb2.InstructionAck(id="", text="", accepted_at=time.time(),
                                             task=task_proto(task) if task is not None else None)

    def GetTask(self, request, context):  # noqa: N802
        task = self.loop.tasks.get(request.id)
        if task is None:
            context.abort(grpc.StatusCode.NOT_FOUND, f"no task {request.id[:100]!r} among the "
                                                     f"{self.loop.tasks.history} most recent")
        return task_proto(task)

    def ListTasks(self, request, context):  # noqa: N802
        return cerebellum_pb2.TaskList(tasks=[task_proto(t) for t in self.loop.tasks.recent()])

    def GetStatus(self, request, context):  # noqa: N802
        return status_proto(self.loop.current_snapshot())

    def GetBrainDebug(self, request, context):  # noqa: N802
        d = self.loop.brain_debug()
        return cerebellum_pb2.BrainDebug(json=d.json, episode_id=d.episode_id, sim_time=d.sim_time)

    def WatchStatus(self, request, context):  # noqa: N802
        interval = max(0.0, request.min_interval_s) if math.isfinite(request.min_interval_s) else 0.0
        try:
            q = self.loop.status.subscribe()
        except WatcherLimitError as err:
            context.abort(grpc.StatusCode.RESOURCE_EXHAUSTED, str(err))
        last = -math.inf
        try:
            yield status_proto(self.loop.current_snapshot())
            last = time.monotonic()
            while context.is_active():
                try:
                    snap = q.get(timeout=0.5)
                except queue.Empty:
                    if not self.loop.running:
                        return
                    continue
                if interval > 0:   # throttled: skip to the newest status
                    while True:
                        try:
                            snap = q.get_nowait()
                        except queue.Empty:
                            break
                    now = time.monotonic()
                    if now - last < interval:
                        continue
                    last = now
                yield status_proto(snap)
        finally:
            self.loop.status.unsubscribe(q)
