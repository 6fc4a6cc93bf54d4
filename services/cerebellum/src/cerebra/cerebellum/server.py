"""`cerebra-cerebellum`: the control loop plus its gRPC service and metrics endpoint."""

from __future__ import annotations

import logging
import signal
import threading
from collections.abc import Callable
from typing import Any

import grpc
from grpc_health.v1 import health

from cerebra.common.grpc_util import add_health_and_reflection, set_serving
from cerebra.common.lanes import HEALTH_CHECK, LaneSpec, laned_server
from cerebra.common.logs import setup_logging
from cerebra.common.metrics import MetricsServer
from cerebra.common.settings import load_settings
from cerebra.v1 import cerebellum_pb2_grpc

from .embodiments import for_kind
from .loop import tune_interpreter
from .loopbase import LoopBase
from .metrics import Metrics
from .robotspec import MOBILE_BASE_KIND, MOBILE_SPEC, RobotSpec, fetch_spec
from .service import SERVICE_NAME, CerebellumServicer
from .settings import CerebellumSettings

EXIT_LOOP_DIED = 1
_SVC = f"/{SERVICE_NAME}/"


def lane_specs(max_watchers: int) -> list[LaneSpec]:
    """The cerebellum's lanes (docs/CONTRACTS.md): Stop alone; the other control calls; status streams;
    health checks; everything else (reflection, health watches). Each lane's cap is its thread count
    and a queue; beyond it RESOURCE_EXHAUSTED."""
    return [LaneSpec("stop", 16, 64), LaneSpec("control", 8, 32),
            LaneSpec("watch", max(1, max_watchers), max(1, max_watchers)),
            LaneSpec("probe", 4, 16), LaneSpec("other", 8, 8)]


LANE_ROUTES = {_SVC + "Stop": "stop", _SVC + "SetInstruction": "control", _SVC + "GetStatus": "control",
               _SVC + "GetBrainDebug": "control", _SVC + "GetTask": "control", _SVC + "ListTasks": "control",
               _SVC + "WatchStatus": "watch", HEALTH_CHECK: "probe"}


def build_grpc_server(loop: LoopBase[Any, Any], cfg: CerebellumSettings) -> tuple[grpc.Server, health.HealthServicer]:
    """The Cerebellum service (plus health and reflection) on its lanes, not yet bound or started."""
    server, _lanes = laned_server(lane_specs(cfg.max_watchers), LANE_ROUTES, "other")
    cerebellum_pb2_grpc.add_CerebellumServicer_to_server(CerebellumServicer(loop), server)
    return server, add_health_and_reflection(server, [SERVICE_NAME])


def robot_spec(cfg: CerebellumSettings) -> RobotSpec | None:
    """The sim's spec (None: drive the mobile base without asking, `--robot mobile_base`)."""
    if cfg.robot == MOBILE_BASE_KIND:
        return None
    spec = fetch_spec(cfg.sim_addr, cfg.robot_spec_wait_s)
    if cfg.robot != "auto" and spec.kind != cfg.robot:
        raise ValueError(f"--robot {cfg.robot}, but the sim at {cfg.sim_addr} serves a {spec.kind!r}")
    return spec


def build_loop(cfg: CerebellumSettings, spec: RobotSpec | None, metrics: Metrics,
               on_death: Callable[[], None]) -> LoopBase[Any, Any]:
    """The loop of the robot the spec names (embodiments.py); no spec: the mobile base."""
    kind = spec.kind if spec is not None else MOBILE_BASE_KIND
    return for_kind(kind).build_loop(cfg, spec or MOBILE_SPEC, metrics, on_death)


def main(argv: list[str] | None = None) -> int:
    cfg = load_settings(CerebellumSettings, argv, prog="cerebra-cerebellum")
    log = setup_logging("cerebellum", cfg.log_level)
    logging.getLogger("httpx").setLevel(logging.WARNING)
    done, died = threading.Event(), threading.Event()
    health_ref: list[health.HealthServicer] = []

    def on_loop_death() -> None:
        """From the dying loop thread: not serving at once, then the main thread exits non-zero."""
        if health_ref:
            set_serving(health_ref[0], [SERVICE_NAME], serving=False)
        log.error("control loop stopped unexpectedly: not serving, exiting")
        died.set()
        done.set()

    try:
        spec = robot_spec(cfg)
    except (grpc.RpcError, ValueError) as err:
        log.error("no robot spec from the sim at %s: %s", cfg.sim_addr, err)
        return 1
    metrics = Metrics()
    try:
        loop = build_loop(cfg, spec, metrics, on_loop_death)
    except (ValueError, grpc.RpcError) as err:   # a spec or scene the safety layer cannot guard (e.g. no dx/dy/dz)
        log.error("cannot drive the robot %r the sim at %s serves: %s", spec.name if spec else "", cfg.sim_addr, err)
        return 1
    server, health_servicer = build_grpc_server(loop, cfg)
    health_ref.append(health_servicer)
    port = server.add_insecure_port(f"{cfg.host}:{cfg.grpc_port}")
    if port == 0:
        log.error("cannot bind gRPC port %s:%d", cfg.host, cfg.grpc_port)
        return 1
    metrics_srv = MetricsServer(cfg.host, cfg.metrics_port, ready=lambda: loop.running and loop.sim.connected,
                                registry=metrics.registry)
    metrics_srv.start()
    server.start()
    loop.start()
    tune_interpreter()
    set_serving(health_servicer, [SERVICE_NAME])
    if died.is_set():   # it died before it was marked serving
        set_serving(health_servicer, [SERVICE_NAME], serving=False)
    log.info("cerebellum up: gRPC %s:%d, metrics %d, sim %s, brain %s, %s, %.0f Hz, robot %s",
             cfg.host, port, metrics_srv.port, cfg.sim_addr, cfg.brain_url or "(none: fallback only)",
             "lockstep" if cfg.lockstep else "realtime", loop.status.latest.control_hz,
             spec.kind if spec else MOBILE_BASE_KIND)

    def on_signal(signum: int, _frame: object) -> None:
        log.info("signal %d: stopping the robot, then exiting", signum)
        done.set()

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    while not done.wait(0.5):
        pass
    set_serving(health_servicer, [SERVICE_NAME], serving=False)
    loop.stop(send_stop=True)
    server.stop(grace=2.0).wait(3.0)
    metrics_srv.stop()
    log.info("bye")
    return EXIT_LOOP_DIED if died.is_set() else 0


if __name__ == "__main__":
    raise SystemExit(main())
