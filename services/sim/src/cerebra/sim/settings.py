"""Sim settings (env prefix SIM_, every one also a CLI flag). Imports no MuJoCo."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, field_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

from cerebra.sim.embodiments import EMBODIMENTS, all_scenarios

ALL_SCENARIOS = all_scenarios()


class SimSettings(BaseSettings):
    """cerebra-sim: MuJoCo TurtleBot3-Waffle-class robot in walled arenas, or (scenarios lift, stack,
    pick_place_can) a robosuite Panda arm on a table, over gRPC."""

    model_config = SettingsConfigDict(env_prefix="SIM_", extra="ignore")

    host: str = Field("0.0.0.0", description="address to bind (gRPC and metrics)")
    grpc_port: int = Field(50051, ge=0, le=65535, description="gRPC port (0 = ephemeral)")
    metrics_port: int = Field(9101, ge=0, le=65535, description="HTTP /metrics /healthz /readyz port (0 = ephemeral)")
    clock: Literal["realtime", "lockstep"] = Field("realtime", description="realtime or lockstep (deterministic)")
    scenario: str = Field("stage1", description=(
        "first scenario, which also picks the robot: "
        + "; ".join(f"{', '.join(e.scenarios)} ({e.kind})" for e in EMBODIMENTS)))
    seed: int = Field(0, ge=0, description="seed of the first episode")
    camera_width: int = Field(320, ge=16, le=1920)
    camera_height: int = Field(240, ge=16, le=1080)
    arm_camera_width: int = Field(128, ge=16, le=1024, description="arm: width of each camera (agentview, eye in hand)")
    arm_camera_height: int = Field(128, ge=16, le=1024, description="arm: height of each camera")
    camera_hz: float = Field(10.0, gt=0, le=100, description="camera rate (capped at lidar_hz: one frame per observation)")
    lidar_hz: float = Field(10.0, gt=0, le=100, description="observation (lidar sweep) rate, realtime clock")
    obs_latency_ms: float = Field(15.0, ge=0, le=1000, description=(
        "realtime: each observation leaves this long after its capture time, a fixed sensor-pipeline "
        "latency, so arrivals keep a steady 1/lidar_hz clock whatever the (CPU) render takes; an "
        "observation built later leaves at once; capped at half the observation period; 0 = as soon as built"))
    physics_hz: float = Field(500.0, ge=50, le=5000, description="physics step rate (timestep = 1/physics_hz)")
    jpeg_quality: int = Field(80, ge=1, le=100)
    twist_timeout_s: float = Field(0.5, gt=0, description=(
        "realtime watchdog: no twist (action) for this long stops the wheels (holds the arm's pose)"))
    gl: Literal["egl", "osmesa", "glfw", ""] = Field("", description="MUJOCO_GL backend; empty = env MUJOCO_GL or egl")
    log_level: str = Field("INFO")

    @field_validator("scenario")
    @classmethod
    def _known_scenario(cls, v: str) -> str:
        if v not in ALL_SCENARIOS:
            raise ValueError(f"must be one of {', '.join(ALL_SCENARIOS)}")
        return v
