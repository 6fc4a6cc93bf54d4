"""`cerebra-sim`: the gRPC server (cerebra.v1.Sim + health + reflection) and Prometheus metrics.

MuJoCo is imported only after MUJOCO_GL is set from the settings, hence the
late imports of the engine.
"""

from __future__ import annotations

import logging
import os
import signal
import sys
import threading
from collections.abc import Iterator
from typing import TYPE_CHECKING, Any

import grpc

from cerebra.common.grpc_util import add_health_and_reflection, set_serving
from cerebra.common.lanes import HEALTH_CHECK, LaneSpec, laned_server
from cerebra.common.logs import setup_logging
from cerebra.common.metrics import MetricsServer
from cerebra.common.settings import load_settings
from cerebra.common.text import printable
from cerebra.sim.settings import SimSettings
from cerebra.v1 import sim_pb2, sim_pb2_grpc

if TYPE_CHECKING:
    from cerebra.sim.engineapi import Engine

SERVICE_NAME = sim_pb2.DESCRIPTOR.services_by_name["Sim"].full_name
log = logging.getLogger("cerebra.sim")
_SVC = f"/{SERVICE_NAME}/"
MAX_SCENARIO_NAME = 64   # a longer Reset scenario is refused without being echoed
MAX_OBS_STREAMS = 32   # StreamObservations at once; one more gets RESOURCE_EXHAUSTED (docs/CONTRACTS.md)

# The sim's lanes (cerebra.common.lanes): the twist/action path alone, so open streams or header-only
# calls never keep the cerebellum's commands from the wheels; the other unary calls; observation
# streams; health checks; everything else (reflection, health watches, methods not named here).
LANES = [LaneSpec("twist", 8, 16), LaneSpec("control", 8, 32), LaneSpec("stream", MAX_OBS_STREAMS, MAX_OBS_STREAMS),
         LaneSpec("probe", 4, 16), LaneSpec("other", 8, 8)]
LANE_ROUTES = {_SVC + "SendTwist": "twist", _SVC + "SendAction": "twist", _SVC + "RequestFrames": "twist",
               _SVC + "StreamObservations": "stream",
               _SVC + "Reset": "control", _SVC + "GetGroundTruth": "control", _SVC + "GetArena": "control",
               _SVC + "GetRobotSpec": "control", HEALTH_CHECK: "probe"}


class SimServicer(sim_pb2_grpc.SimServicer):
    def __init__(self) -> None:
        self.engine: Engine | None = None

    def _engine(self, context: grpc.ServicerContext) -> Engine:
        engine = self.engine
        if engine is None:
            context.abort(grpc.StatusCode.UNAVAILABLE, "scene is still loading")
            raise AssertionError("unreachable: abort raises")
        return engine

    def StreamObservations(self, request: sim_pb2.StreamObservationsRequest,  # noqa: N802
                           context: grpc.ServicerContext) -> Iterator[sim_pb2.Observation]:
        from cerebra.sim import metrics
        from cerebra.sim.frames import DemandError

        engine = self._engine(context)
        try:
            demand = engine.broadcaster.demand(request)
        except DemandError as err:
            context.abort(grpc.StatusCode.INVALID_ARGUMENT, str(err))
        sub = engine.broadcaster.subscribe(demand)
        context.add_callback(sub.close)
        sent = {cam: metrics.FRAMES_SENT.labels(camera=cam, subscriber=demand.kind) for cam in demand.cameras}
        try:
            while context.is_active() and not sub.closed:
                obs = sub.get(timeout=0.5)
                if obs is not None:
                    yield obs
                    for f in ([obs.frame] if obs.frame.jpeg else []) + [f for f in obs.frames if f.jpeg]:
                        counter = sent.get(f.name)
                        if counter is not None:
                            counter.inc()
        finally:
            engine.broadcaster.unsubscribe(sub)

    def RequestFrames(self, request: sim_pb2.RequestFramesRequest,  # noqa: N802
                      context: grpc.ServicerContext) -> sim_pb2.RequestFramesResponse:
        from cerebra.sim import metrics
        from cerebra.sim.frames import DemandError

        engine = self._engine(context)
        try:
            found = engine.broadcaster.request_frames(request.subscriber_id, request.cameras)
        except DemandError as err:
            context.abort(grpc.StatusCode.INVALID_ARGUMENT, str(err))
        if not found:
            context.abort(grpc.StatusCode.NOT_FOUND, f"no subscriber {request.subscriber_id!r} that takes frames "
                          "is streaming observations (StreamObservationsRequest.subscriber_id)")
        kind = engine.broadcaster.kind_of(request.subscriber_id)
        metrics.FRAME_REQUESTS.labels(subscriber=kind).inc()
        return sim_pb2.RequestFramesResponse(seq=engine.latest_seq)

    def SendTwist(self, request: sim_pb2.Twist, context: grpc.ServicerContext) -> sim_pb2.TwistAck:  # noqa: N802
        from cerebra.sim.actions import TwistError, WrongRobotError

        engine = self._engine(context)
        try:
            return engine.send_twist(request.linear_x, request.angular_z)
        except TwistError as err:
            context.abort(grpc.StatusCode.INVALID_ARGUMENT, str(err))
        except WrongRobotError as err:
            context.abort(grpc.StatusCode.FAILED_PRECONDITION, str(err))
        raise AssertionError("unreachable: abort raises")

    def SendAction(self, request: sim_pb2.ActionVector,  # noqa: N802
                   context: grpc.ServicerContext) -> sim_pb2.ActionAck:
        from cerebra.sim.actions import ActionError

        engine = self._engine(context)
        try:
            return engine.send_action(list(request.values))
        except ActionError as err:
            context.abort(grpc.StatusCode.INVALID_ARGUMENT, str(err))
        raise AssertionError("unreachable: abort raises")

    def GetRobotSpec(self, request: sim_pb2.GetRobotSpecRequest,  # noqa: N802
                     context: grpc.ServicerContext) -> sim_pb2.RobotSpec:
        return self._engine(context).robot_spec()

    def Reset(self, request: sim_pb2.ResetRequest, context: grpc.ServicerContext) -> sim_pb2.ResetResponse:  # noqa: N802
        engine = self._engine(context)
        names = engine.scenario_names
        if len(request.scenario) > MAX_SCENARIO_NAME:   # never echoed: a status message must stay small
            context.abort(grpc.StatusCode.INVALID_ARGUMENT, f"scenario name of {len(request.scenario)} characters, "
                          f"more than {MAX_SCENARIO_NAME}; expected one of {', '.join(names)}")
        if request.scenario and request.scenario not in names:
            context.abort(grpc.StatusCode.INVALID_ARGUMENT, f"unknown scenario {printable(request.scenario)!r} for "
                          f"the {engine.kind} this sim serves; expected one of {', '.join(names)}")
        arena = engine.reset(request.scenario, request.seed)
        return sim_pb2.ResetResponse(episode_id=arena.episode_id, arena=arena)

    def GetGroundTruth(self, request: sim_pb2.GetGroundTruthRequest,  # noqa: N802
                       context: grpc.ServicerContext) -> sim_pb2.GroundTruth:
        return self._engine(context).ground_truth()

    def GetArena(self, request: sim_pb2.GetArenaRequest, context: grpc.ServicerContext) -> sim_pb2.Arena:  # noqa: N802
        return self._engine(context).arena()


def build_engine(settings: SimSettings) -> Engine:
    """The first scenario picks the robot (embodiments.py)."""
    from cerebra.sim.embodiments import for_scenario

    return for_scenario(settings.scenario).build(settings)


def main(argv: list[str] | None = None) -> int:
    settings = load_settings(SimSettings, argv, prog="cerebra-sim")
    setup_logging("sim", settings.log_level)
    os.environ["MUJOCO_GL"] = settings.gl or os.environ.get("MUJOCO_GL") or "egl"
    # Physics, render and gRPC threads share one GIL: hand it over every 0.5 ms (not 5 ms), so a
    # SendTwist or an observation on its way out never waits behind a physics batch.
    sys.setswitchinterval(0.0005)

    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, lambda *_: stop.set())

    servicer = SimServicer()
    started = start_grpc(servicer, settings.host, settings.grpc_port, settings.metrics_port, 64, "sim-grpc",
                         "loading")
    if started is None:
        return 1
    server, health, metrics_server = started

    engine = build_engine(settings)
    engine.start()
    servicer.engine = engine
    set_serving(health, [SERVICE_NAME])
    cams = ", ".join(f"{c.name} {c.width}x{c.height}" for c in engine.robot_spec().cameras)
    log.info("serving: %s, clock=%s scenario=%s seed=%d, cameras %s", engine.kind, settings.clock,
             settings.scenario, settings.seed, cams)

    stop.wait()
    log.info("shutting down")
    set_serving(health, [SERVICE_NAME], serving=False)
    engine.broadcaster.close()
    server.stop(grace=2.0).wait()
    engine.stop()
    metrics_server.stop()
    log.info("stopped")
    return 0


def start_grpc(servicer: SimServicer, host: str, grpc_port: int, metrics_port: int, max_workers: int,
               thread_prefix: str, not_serving_while: str) -> tuple[grpc.Server, Any, MetricsServer] | None:
    """The Sim gRPC server (health NOT_SERVING until the caller says otherwise) and the metrics server,
    started; None (logged) when the gRPC port cannot be bound. Shared by the sim and the robot bridge."""
    del max_workers, thread_prefix   # every call runs on the lanes' threads
    server, _lanes = laned_server(LANES, LANE_ROUTES, "other", options=[("grpc.so_reuseport", 0)])
    sim_pb2_grpc.add_SimServicer_to_server(servicer, server)
    health = add_health_and_reflection(server, [SERVICE_NAME])
    port = server.add_insecure_port(f"{host}:{grpc_port}")
    if port == 0:
        log.error("cannot bind gRPC port %s:%d", host, grpc_port)
        return None
    server.start()
    metrics_server = MetricsServer(host, metrics_port, ready=lambda: servicer.engine is not None).start()
    log.info("gRPC listening on %s:%d (NOT_SERVING while %s), metrics on %s:%d",
             host, port, not_serving_while, host, metrics_server.port)
    return server, health, metrics_server


if __name__ == "__main__":
    raise SystemExit(main())
