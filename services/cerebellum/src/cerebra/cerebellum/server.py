"""`cerebra-cerebellum`: the control loop plus its gRPC service and metrics endpoint."""

from __future__ import annotations

import logging
import signal
import threading
from concurrent import futures

import grpc

from cerebra.common.grpc_util import add_health_and_reflection, set_serving
from cerebra.common.logs import setup_logging
from cerebra.common.metrics import MetricsServer
from cerebra.common.settings import load_settings
from cerebra.v1 import cerebellum_pb2_grpc

from .loop import CerebellumLoop, tune_interpreter
from .metrics import Metrics
from .service import SERVICE_NAME, CerebellumServicer
from .settings import CerebellumSettings


def main(argv: list[str] | None = None) -> int:
    cfg = load_settings(CerebellumSettings, argv, prog="cerebra-cerebellum")
    log = setup_logging("cerebellum", cfg.log_level)
    logging.getLogger("httpx").setLevel(logging.WARNING)
    metrics = Metrics()
    loop = CerebellumLoop(cfg, metrics)
    server = grpc.server(futures.ThreadPoolExecutor(max_workers=16, thread_name_prefix="grpc"))
    cerebellum_pb2_grpc.add_CerebellumServicer_to_server(CerebellumServicer(loop), server)
    health = add_health_and_reflection(server, [SERVICE_NAME])
    port = server.add_insecure_port(f"{cfg.host}:{cfg.grpc_port}")
    if port == 0:
        log.error("cannot bind gRPC port %s:%d", cfg.host, cfg.grpc_port)
        return 1
    metrics_srv = MetricsServer(cfg.host, cfg.metrics_port, ready=lambda: loop.running and loop.sim.connected,
                                registry=metrics.registry).start()
    server.start()
    loop.start()
    tune_interpreter()
    set_serving(health, [SERVICE_NAME])
    log.info("cerebellum up: gRPC %s:%d, metrics %d, sim %s, brain %s, %s, %.0f Hz",
             cfg.host, port, metrics_srv.port, cfg.sim_addr, cfg.brain_url or "(none: fallback only)",
             "lockstep" if cfg.lockstep else "realtime", cfg.control_hz)

    done = threading.Event()

    def on_signal(signum: int, _frame: object) -> None:
        log.info("signal %d: stopping the robot, then exiting", signum)
        done.set()

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    while not done.wait(0.5):
        if not loop.running:
            log.error("control loop stopped unexpectedly")
            break
    set_serving(health, [SERVICE_NAME], serving=False)
    loop.stop(send_stop=True)
    server.stop(grace=2.0).wait(3.0)
    metrics_srv.stop()
    log.info("bye")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
