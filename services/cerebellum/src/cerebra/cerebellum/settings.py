"""Cerebellum settings: env `CEREBELLUM_*` and CLI flags (flags win); robot facts from `MOBILE_BASE`."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, ValidationInfo, field_validator, model_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

from cerebra.common.robot import MOBILE_BASE


class CerebellumSettings(BaseSettings):
    """Every knob of the safety loop; each is also a `--kebab-case` flag."""

    model_config = SettingsConfigDict(env_prefix="CEREBELLUM_", extra="ignore")

    # Endpoints
    sim_addr: str = Field(default="127.0.0.1:50051", description="sim gRPC address host:port")
    brain_url: str = Field(default="http://127.0.0.1:8000", description="brain base URL; empty = no brain (fallback only)")
    host: str = Field(default="0.0.0.0", description="bind address of the gRPC and metrics servers")
    grpc_port: int = Field(default=50052, ge=0, le=65535, description="Cerebellum gRPC port (0 = ephemeral)")
    metrics_port: int = Field(default=9102, ge=0, le=65535, description="Prometheus /metrics /healthz /readyz port (0 = ephemeral)")

    # Rates and brain calls
    control_hz: float = Field(default=10.0, gt=0, le=200, description="control tick rate")
    brain_hz: float = Field(default=0.2, gt=0, le=100, description="brain request rate")
    brain_timeout_s: float = Field(default=4.0, gt=0, description="HTTP timeout per brain request")
    brain_backoff_s: float = Field(default=1.0, ge=0, description="no brain request for this long after a failure")
    action_freshness_s: float = Field(default=6.0, ge=0, description="brain actions older than this are dropped; 0 = derive from brain_hz")
    max_image_age_s: float = Field(default=1.0, gt=0, description="frames older than this are not sent to the brain; "
                                   "brain_timeout_s + max_image_age_s must not exceed the action freshness")
    send_sensor_context: bool = Field(default=True, description="send the lidar summary with each brain request")
    send_full_scan: bool = Field(default=True, description="sensor_context version 2: add every ray (scan_full) "
                                 "and the odometry pose (docs/CONTRACTS.md)")
    frames_on_demand: bool = Field(default=True, description="ask the sim for camera frames only when a brain "
                                   "request is due (the sim renders nothing else for this loop); off = every frame")
    jpeg_quality: int = Field(default=80, ge=1, le=100, description="JPEG quality used when a frame must be re-encoded")
    reencode_jpeg: bool = Field(default=False, description="always re-encode frames at jpeg_quality (non-JPEG frames always are)")
    chunk_threshold: float = Field(default=0.5, ge=0, le=1, description="ask for a new chunk when this fraction of it is left")
    chunk_overlap: Literal["latest", "blend"] = Field(default="latest", description="how a new chunk meets the old one's queued actions")
    max_chunk_len: int = Field(default=100, ge=1, description="a brain chunk longer than this is a bad answer")
    min_action_dt_s: float = Field(default=0.01, gt=0, description="a chunk's action_dt_s below this is a bad answer")
    chunk_blend_weight: float = Field(default=0.7, ge=0, le=1, description="weight of the new chunk in blend mode")

    # Status watchers
    max_watchers: int = Field(default=32, ge=1, le=1000,
                              description="WatchStatus streams at once; one more gets RESOURCE_EXHAUSTED")

    # Tasks (an instruction's lifecycle, docs/CONTRACTS.md)
    task_time_limit_s: float = Field(default=300.0, ge=0, le=86400, description="a task still running after this "
                                     "long (loop clock) ends failed, 'time limit'; 0 = none; SetInstruction may set its own")
    task_history: int = Field(default=20, ge=1, le=1000, description="tasks kept for GetTask/ListTasks (newest)")
    task_success_check: Literal["none", "sim"] = Field(
        default="none", description="sim: a task also succeeds when the sim's own success check holds (GetGroundTruth "
        "task_success / reached: ground truth, done_by embodiment), for brains that never say done (LeRobot)")
    task_state_file: str = Field(default="", description="JSON file the recent tasks are kept in across a restart "
                                 "(a task running at the restart ends interrupted); empty = not kept")

    # Decision rules
    stop_when_no_instruction: bool = Field(default=True, description="publish a zero twist while there is no instruction")
    obstacle_distance_m: float = Field(default=MOBILE_BASE.hard_avoid_m, gt=0, description="hard avoid when the front sector minimum is below this")
    front_sector_deg: float = Field(default=15.0, gt=0, le=90, description="front sector half width")
    side_sector_deg: float = Field(default=20.0, gt=0, le=90, description="side sector half width around +-90 deg")
    avoid_ang: float = Field(default=0.9, gt=0, description="hard-avoid turn rate, rad/s")
    fallback_lin: float = Field(default=0.15, description="fallback forward speed, m/s")
    dark_threshold: float = Field(default=60.0, ge=0, le=255, description="centre-third grey mean below this = dark image")
    dark_ang: float = Field(default=0.8, description="fallback turn rate when the image is dark, rad/s")
    max_lin: float = Field(default=MOBILE_BASE.max_lin, gt=0, description="robot linear limit, m/s")
    max_ang: float = Field(default=MOBILE_BASE.max_ang, gt=0, description="robot angular limit, rad/s")
    accel_lin: float = Field(default=0.5, ge=0, description="linear ramp, m/s^2 (0 disables)")
    accel_ang: float = Field(default=2.0, ge=0, description="angular ramp, rad/s^2 (0 disables)")
    lin_scale: float = Field(default=1.0, description="applied to linear_x before the clamp")
    ang_scale: float = Field(default=1.0, description="applied to angular_z before the clamp")
    obs_timeout_s: float = Field(default=0.5, gt=0, description="stop when no observation arrived for this long")
    scan_max_age_s: float = Field(default=0.5, gt=0, description="stop when the scan is older than this")

    # Footprint safety check
    safety_check: bool = Field(default=True, description="forward-simulate each command over the footprint")
    safety_horizon_s: float = Field(default=1.0, gt=0, le=5, description="how far ahead the footprint check looks")
    safety_step_s: float = Field(default=0.05, gt=0, le=0.5, description="time step of the footprint check")
    safety_margin_m: float = Field(default=0.03, ge=0, le=0.5, description="clearance kept around the footprint")
    safety_escape: bool = Field(default=True, description="when a command is blocked, turn (or back) away if that is safe")
    moving_obstacles: bool = Field(default=True, description="track moving scan clusters; yield to, or evade, "
                                   "those the robot's motion would meet")
    moving_horizon_s: float = Field(default=1.5, gt=0, le=5, description="how far ahead moving obstacles are predicted")
    moving_margin_m: float = Field(default=0.05, ge=0, le=0.5, description="clearance kept to a moving obstacle")

    # Robot
    robot: Literal["auto", "mobile_base", "arm"] = Field(
        default="auto", description="the robot to drive; auto = the kind in the sim's GetRobotSpec (waited for)")
    robot_spec_wait_s: float = Field(default=120.0, gt=0, description="auto: how long to wait for the sim's "
                                     "GetRobotSpec at start-up before giving up (exit 1)")

    # Clock
    lockstep: bool = Field(default=False, description="tick once per observation on sim time (sim --clock lockstep)")
    lockstep_watchdog_s: float = Field(default=2.0, gt=0, description="lockstep: re-tick when no observation came for this long (wall)")
    log_level: str = Field(default="INFO", description="log level")

    @field_validator("max_image_age_s")
    @classmethod
    def _answers_can_be_fresh(cls, v: float, info: ValidationInfo) -> float:
        """A request's answer must be usable in the worst case: frame max_image_age_s old when sent,
        answered at brain_timeout_s, still within the action freshness (counted from the frame)."""
        timeout, fresh, hz = (info.data.get(k) for k in ("brain_timeout_s", "action_freshness_s", "brain_hz"))
        if not isinstance(timeout, float) or not isinstance(fresh, float) or not isinstance(hz, float):
            return v   # those failed their own validation
        freshness = action_freshness(fresh, hz)
        if timeout + v > freshness + 1e-9:
            raise ValueError(
                f"brain_timeout_s ({timeout:g}) + max_image_age_s ({v:g}) = {timeout + v:g} s exceeds the action "
                f"freshness ({freshness:g} s, action_freshness_s {fresh:g}): every late answer would be stale; "
                "lower brain_timeout_s or max_image_age_s, or raise action_freshness_s")
        return v

    @model_validator(mode="after")
    def _check(self) -> CerebellumSettings:
        if self.brain_url and not self.brain_url.startswith(("http://", "https://")):
            raise ValueError("brain_url must start with http:// or https:// (or be empty)")
        return self

    @property
    def period_s(self) -> float:
        return 1.0 / self.control_hz

    @property
    def freshness_s(self) -> float:
        return action_freshness(self.action_freshness_s, self.brain_hz)


def action_freshness(setting_s: float, brain_hz: float) -> float:
    """Action freshness; a setting of 0 derives it from the brain rate (1.6 periods, at most 5 s)."""
    if setting_s > 0:
        return setting_s
    return min(1.6 / brain_hz, 5.0)
