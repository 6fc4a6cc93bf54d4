"""`cerebra-robot-bridge` settings: its own (env prefix ROBOT_BRIDGE_, every one also a CLI flag, as the
other services) and the robot's, which are LeRobot's own `--robot.*` flags parsed by draccus exactly
as `lerobot-record` / `lerobot-teleoperate` parse them (`--robot.type=so100_follower --robot.port=...`)."""

from __future__ import annotations

import sys
from collections.abc import Sequence
from dataclasses import make_dataclass
from typing import Any

from pydantic import Field
from pydantic_settings import BaseSettings, SettingsConfigDict

ROBOT_PREFIX = "--robot."
DEFAULT_FPS = 30.0  # lerobot-record's default, for a robot that names no control rate of its own


class BridgeSettings(BaseSettings):
    """cerebra-robot-bridge: serves one LeRobot robot (given by LeRobot's own --robot.type=... --robot.*
    flags, e.g. --robot.type=so100_follower --robot.port=/dev/ttyACM0 --robot.id=my_arm, or
    --robot.type=cerebra_sim_arm) over the cerebra Sim gRPC contract, realtime clock only."""

    model_config = SettingsConfigDict(env_prefix="ROBOT_BRIDGE_", extra="ignore")

    host: str = Field("0.0.0.0", description="address to bind (gRPC and metrics)")
    grpc_port: int = Field(50051, ge=0, le=65535, description="gRPC port (0 = ephemeral); the sim's default")
    metrics_port: int = Field(9101, ge=0, le=65535, description="HTTP /metrics /healthz /readyz port (0 = ephemeral)")
    fps: float = Field(0.0, ge=0, le=200, description=(
        f"observation and control rate, Hz; 0 = the robot's own (cerebra_sim_arm: 20), else {DEFAULT_FPS:g}"))
    jpeg_quality: int = Field(80, ge=1, le=100)
    gl: str = Field("", description="MUJOCO_GL backend for cerebra_sim_arm; empty = env MUJOCO_GL or egl")
    log_level: str = Field("INFO")


def split_args(argv: Sequence[str]) -> tuple[list[str], list[str]]:
    """(the bridge's own flags, the `--robot.*` flags with their values) from one command line."""
    own: list[str] = []
    robot: list[str] = []
    args = list(argv)
    i = 0
    while i < len(args):
        arg = args[i]
        if arg.startswith(ROBOT_PREFIX):
            robot.append(arg)
            if "=" not in arg and i + 1 < len(args) and not args[i + 1].startswith("--"):
                robot.append(args[i + 1])  # `--robot.port /dev/ttyACM0`
                i += 1
        else:
            own.append(arg)
        i += 1
    return own, robot


def _register_robots() -> None:
    """Make every robot and camera type choosable: LeRobot's (as its CLIs import them), plugins, and
    cerebra_sim_arm."""
    from lerobot.cameras.opencv import OpenCVCameraConfig  # noqa: F401 (imported to register their configs)
    from lerobot.cameras.realsense import RealSenseCameraConfig  # noqa: F401
    from lerobot.robots import (  # noqa: F401 (imported to register their configs)
        bi_so_follower,
        koch_follower,
        omx_follower,
        so_follower,
    )
    from lerobot.utils.import_utils import register_third_party_plugins

    import cerebra.sim.robot.config_cerebra_sim_arm  # noqa: F401

    register_third_party_plugins()


def load_plugins(robot_args: Sequence[str]) -> list[str]:
    """Import the packages named by `--robot.discover_packages_path=...` (a robot outside LeRobot registers
    its config there), as LeRobot's parser does; returns the flags without those."""
    from lerobot.configs import parser

    args = list(robot_args)
    for flag, path in parser.parse_plugin_args(parser.PLUGIN_DISCOVERY_SUFFIX, args).items():
        try:
            parser.load_plugin(path)
        except parser.PluginLoadError as err:
            print(f"cerebra-robot-bridge: --{flag}: {err}", file=sys.stderr)
            raise SystemExit(2) from None
        args = parser.filter_arg(flag, args)
    return args


def parse_robot_config(robot_args: Sequence[str]) -> Any:
    """LeRobot's RobotConfig from `--robot.*` flags (draccus, as LeRobot's CLIs); exit 2 when invalid."""
    if not any(a.startswith(f"{ROBOT_PREFIX}type") for a in robot_args):
        print("cerebra-robot-bridge: --robot.type=... is required (e.g. so100_follower, cerebra_sim_arm)",
              file=sys.stderr)
        raise SystemExit(2)
    import draccus
    from lerobot.robots.config import RobotConfig

    _register_robots()
    args = load_plugins(robot_args)
    robot_args_cls = make_dataclass("RobotArgs", [("robot", RobotConfig)])  # `--robot.*`, as LeRobot's CLIs
    try:
        return draccus.parse(config_class=robot_args_cls, args=args, prog="cerebra-robot-bridge").robot
    except (draccus.utils.DecodingError, draccus.utils.ParsingError, ValueError, TypeError) as err:
        why = f"{err} ({err.__cause__})" if err.__cause__ is not None else str(err)
        print(f"cerebra-robot-bridge: invalid --robot.* flags: {why}", file=sys.stderr)
        raise SystemExit(2) from None
