"""`cerebra-robot-bridge`: one LeRobot `Robot` (any `--robot.type`) served over the cerebra Sim gRPC
contract, so the cerebellum, gateway and tools drive a real arm as they drive the arm sim.

The robot is built by LeRobot's own `make_robot_from_config` from LeRobot's own `--robot.*` flags and
connected without interactive calibration (run `lerobot-calibrate` first; an uncalibrated robot is
refused, exit 2). gRPC: GetRobotSpec from the robot's features; StreamObservations at the control rate
(named upright JPEG frames + the named state); SendAction -> robot.send_action (wrong length or NaN/inf
-> INVALID_ARGUMENT); SendTwist -> FAILED_PRECONDITION; Reset -> a new episode (cerebra_sim_arm) or,
for a real robot, only a new episode id and clock; GetGroundTruth -> FAILED_PRECONDITION for a real
robot. Health goes SERVING once the robot is connected. SIGTERM/SIGINT: NOT_SERVING, streams end, the
server stops (2 s grace), then `robot.disconnect()` (a real arm's torque goes off, as in LeRobot).
"""

from __future__ import annotations

import logging
import os
import signal
import sys
import threading
from typing import Any

import grpc

from cerebra.common.grpc_util import set_serving
from cerebra.common.logs import setup_logging
from cerebra.common.settings import load_settings
from cerebra.sim.actions import ActionError
from cerebra.sim.robot.link import ActionDroppedError, NoGroundTruthError, RobotLink, control_period
from cerebra.sim.robot.settings import DEFAULT_FPS, BridgeSettings, parse_robot_config, split_args
from cerebra.sim.server import SERVICE_NAME, SimServicer, start_grpc
from cerebra.v1 import sim_pb2

log = logging.getLogger("cerebra.sim.robot")


def still_wanted(context: grpc.ServicerContext) -> bool:
    """The caller still waits for this call (not cancelled, deadline not passed)."""
    left = context.time_remaining()
    return bool(context.is_active()) and (left is None or left > 0)


class BridgeServicer(SimServicer):
    """The sim's servicer over a `RobotLink` (the same engine surface); ground truth only from a sim;
    an action the robot was too busy to take before its caller gave up is never sent late."""

    def __init__(self) -> None:
        super().__init__()
        self.link: RobotLink | None = None

    def attach(self, link: RobotLink) -> None:
        self.link = link
        self.engine = link   # RobotLink is an engineapi.Engine

    def SendAction(self, request: sim_pb2.ActionVector,  # noqa: N802
                   context: grpc.ServicerContext) -> sim_pb2.ActionAck:
        self._engine(context)  # UNAVAILABLE while the robot connects
        assert self.link is not None
        try:
            return self.link.send_action(list(request.values), wanted=lambda: still_wanted(context))
        except ActionError as err:
            context.abort(grpc.StatusCode.INVALID_ARGUMENT, str(err))
        except ActionDroppedError as err:
            context.abort(grpc.StatusCode.ABORTED, str(err))
        except (ConnectionError, OSError, TimeoutError) as err:  # off the bus, a failed write (LeRobot's errors)
            log.warning("the robot did not take an action: %s", err)
            context.abort(grpc.StatusCode.UNAVAILABLE, f"the robot did not take the action: {err}")
        raise AssertionError("unreachable: abort raises")

    def GetGroundTruth(self, request: sim_pb2.GetGroundTruthRequest,  # noqa: N802
                       context: grpc.ServicerContext) -> sim_pb2.GroundTruth:
        try:
            return super().GetGroundTruth(request, context)
        except NoGroundTruthError as err:
            context.abort(grpc.StatusCode.FAILED_PRECONDITION, str(err))
        raise AssertionError("unreachable: abort raises")


def connect_robot(robot_cfg: Any) -> Any:
    """LeRobot's robot from its config, connected; SystemExit(2) when it is not calibrated."""
    from lerobot.robots.utils import make_robot_from_config

    robot = make_robot_from_config(robot_cfg)
    robot.connect(calibrate=False)  # a server has no one at the keyboard: calibration is lerobot-calibrate's
    require_calibrated(robot, robot_cfg.type, robot_cfg.id)
    return robot


def require_calibrated(robot: Any, robot_type: str, robot_id: str | None) -> None:
    """A connected robot that is not calibrated is disconnected again, and SystemExit(2) says what to run."""
    if robot.is_calibrated:
        return
    robot.disconnect()
    log.error("the %s %r is not calibrated: run lerobot-calibrate --robot.type=%s --robot.port=... "
              "--robot.id=%s first", robot_type, robot_id, robot_type, robot_id)
    raise SystemExit(2)


def serve(settings: BridgeSettings, robot_cfg: Any, stop: threading.Event) -> int:
    servicer = BridgeServicer()
    started = start_grpc(servicer, settings.host, settings.grpc_port, settings.metrics_port, 32, "bridge-grpc",
                         "connecting")
    if started is None:
        return 1
    server, health, metrics_server = started
    link: RobotLink | None = None
    try:
        try:
            robot = connect_robot(robot_cfg)
        except (OSError, ConnectionError, RuntimeError, ImportError, ValueError) as err:
            log.error("cannot connect %s: %s", robot_cfg.type, err)
            return 1
        link = RobotLink(robot, robot_cfg.type, control_period(robot, settings.fps, DEFAULT_FPS),
                         settings.jpeg_quality)
        link.start()
        servicer.attach(link)
        set_serving(health, [SERVICE_NAME])
        spec = link.robot_spec()
        log.info("serving %s: %d-D action (%s), %d state values, cameras %s, %.1f Hz", spec.name,
                 spec.action.dim, ", ".join(spec.action.names), len(spec.state_names),
                 ", ".join(f"{c.name} {c.width}x{c.height}" for c in spec.cameras) or "none",
                 1.0 / link.period_s)
        stop.wait()
        return 0
    finally:
        log.info("shutting down")
        set_serving(health, [SERVICE_NAME], serving=False)
        if link is not None:
            link.broadcaster.close()
        server.stop(grace=2.0).wait()
        if link is not None:
            link.stop()
        metrics_server.stop()
        log.info("stopped")


def main(argv: list[str] | None = None) -> int:
    own, robot_args = split_args(sys.argv[1:] if argv is None else argv)
    settings = load_settings(BridgeSettings, own, prog="cerebra-robot-bridge")
    setup_logging("robot-bridge", settings.log_level)
    os.environ["MUJOCO_GL"] = settings.gl or os.environ.get("MUJOCO_GL") or "egl"  # before MuJoCo loads
    robot_cfg = parse_robot_config(robot_args)
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    return serve(settings, robot_cfg, stop)


if __name__ == "__main__":
    raise SystemExit(main())
