"""Brain settings: env (BRAIN_* plus the contract's names such as VLA_BACKEND) and CLI flags."""

from __future__ import annotations

from typing import Literal

from pydantic import AliasChoices, Field, field_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

from cerebra.brain.upstream.formats import CLOUD_MODES, CLOUD_ORDER
from cerebra.common import scan
from cerebra.common.brains import BACKENDS, DEFAULT_BACKEND

__all__ = ["BACKENDS", "BrainSettings"]


def _spec(flag: str, env: str) -> AliasChoices:
    """A setting whose env name has no BRAIN_ prefix (docs/CONTRACTS.md), flag --<flag>."""
    return AliasChoices(flag, env)


class BrainSettings(BaseSettings):
    """Every option of cerebra-brain; flags win over env."""

    model_config = SettingsConfigDict(env_prefix="BRAIN_", populate_by_name=True, extra="ignore")

    host: str = Field("0.0.0.0", description="bind address (env BRAIN_HOST)")
    port: int = Field(8000, ge=0, le=65535, description="HTTP port, 0 = ephemeral (env BRAIN_PORT)")
    backend: str = Field(DEFAULT_BACKEND, validation_alias=_spec("backend", "VLA_BACKEND"),
                         description=f"one of {', '.join(BACKENDS)} (env VLA_BACKEND)")
    max_lin: float = Field(5.5, gt=0, validation_alias=_spec("max_lin", "VLA_MAX_LIN"),
                           description="brain-side clamp of linear_x, m/s (env VLA_MAX_LIN)")
    max_ang: float = Field(2.5, gt=0, validation_alias=_spec("max_ang", "VLA_MAX_ANG"),
                           description="brain-side clamp of angular_z, rad/s (env VLA_MAX_ANG)")
    max_body_bytes: int = Field(8 * 1024 * 1024, gt=0, description="request body limit -> 413 (env BRAIN_MAX_BODY_BYTES)")
    max_pixels: int = Field(4_000_000, gt=0, description="image pixel limit, checked from the header (env BRAIN_MAX_PIXELS)")
    body_timeout_s: float = Field(10.0, gt=0, description="an admitted /act request's body must arrive within "
                                  "this, else 408 (env BRAIN_BODY_TIMEOUT_S)")
    refusal_rate: float = Field(200.0, ge=0, description="503 refusals per second a worker answers at once "
                                "(after a burst of 20); more wait their turn, up to 1 s, so clients retrying in a "
                                "tight loop cannot starve admitted requests; 0 = no pacing (env BRAIN_REFUSAL_RATE)")
    queue_size: int = Field(8, ge=0, description="requests allowed to wait for a busy model -> 503 beyond (env BRAIN_QUEUE_SIZE)")
    workers: int = Field(0, ge=0, le=64, description=(
        "server processes sharing the port (env BRAIN_WORKERS); 0 = auto: one per CPU for the stateless "
        "rule backend, 1 for the others (a model or episode state per process would be wrong or wasteful)"))
    rule_threads: int = Field(2, ge=1, le=64, description="worker threads for the rule/adversarial backends (env BRAIN_RULE_THREADS)")
    rule_chunk: int = Field(10, ge=1, le=100, description="rule/adversarial: actions per answer, a short plan "
                            "(1 = a single held action) (env BRAIN_RULE_CHUNK)")
    rule_chunk_dt_s: float = Field(0.1, gt=0, le=5, description="spacing of those actions, s (env BRAIN_RULE_CHUNK_DT_S)")
    log_level: str = Field("INFO", description="env BRAIN_LOG_LEVEL")

    # local-model
    local_model_dir: str = Field("", validation_alias=_spec("local_model_dir", "LOCAL_MODEL_DIR"),
                                 description="folder of a Hugging Face VLM (env LOCAL_MODEL_DIR)")
    local_device: Literal["auto", "cuda", "mps", "cpu"] = Field(
        "auto", validation_alias=_spec("local_device", "LOCAL_DEVICE"), description="env LOCAL_DEVICE")
    local_max_new_tokens: int = Field(64, gt=0, validation_alias=_spec("local_max_new_tokens", "LOCAL_MAX_NEW_TOKENS"))
    local_top_p: float = Field(0.9, gt=0, le=1, validation_alias=_spec("local_top_p", "LOCAL_TOP_P"))
    local_temperature: float = Field(0.7, ge=0, validation_alias=_spec("local_temperature", "LOCAL_TEMPERATURE"))

    # ollama
    ollama_url: str = Field("http://127.0.0.1:11434", validation_alias=_spec("ollama_url", "OLLAMA_URL"))
    ollama_model: str = Field("qwen2.5vl", validation_alias=_spec("ollama_model", "OLLAMA_MODEL"))
    ollama_timeout_s: float = Field(20.0, gt=0, validation_alias=_spec("ollama_timeout_s", "OLLAMA_TIMEOUT_S"))

    # cloud (OpenAI-compatible)
    cloud_base_url: str = Field("", validation_alias=_spec("cloud_base_url", "CLOUD_BASE_URL"),
                                description="e.g. https://api.openai.com/v1 or http://vllm:8000/v1")
    cloud_api_key: str = Field("", validation_alias=_spec("cloud_api_key", "CLOUD_API_KEY"), repr=False)
    cloud_model: str = Field("", validation_alias=_spec("cloud_model", "CLOUD_MODEL"))
    cloud_timeout_s: float = Field(30.0, gt=0, validation_alias=_spec("cloud_timeout_s", "CLOUD_TIMEOUT_S"))
    cloud_max_tokens: int = Field(1024, gt=0, validation_alias=_spec("cloud_max_tokens", "CLOUD_MAX_TOKENS"))
    cloud_temperature: float = Field(0.2, ge=0, validation_alias=_spec("cloud_temperature", "CLOUD_TEMPERATURE"))
    cloud_response_format: str = Field(
        "auto", validation_alias=_spec("cloud_response_format", "CLOUD_RESPONSE_FORMAT"),
        description="auto: probe the server's structured-output modes in order (" + ", ".join(CLOUD_ORDER)
        + ") and use the first it accepts; or force one of " + ", ".join(CLOUD_MODES))

    # lerobot
    lerobot_policy_path: str = Field("", validation_alias=_spec("lerobot_policy_path", "LEROBOT_POLICY_PATH"),
                                     description="local folder or hub id of a LeRobot policy")
    lerobot_device: Literal["auto", "cuda", "mps", "cpu"] = Field(
        "auto", validation_alias=_spec("lerobot_device", "LEROBOT_DEVICE"))
    lerobot_action_dt_s: float = Field(0.1, gt=0, validation_alias=_spec("lerobot_action_dt_s", "LEROBOT_ACTION_DT_S"),
                                       description="spacing of a chunk's actions, s (the dataset's 1/fps); "
                                                   "unset with LEROBOT_ROBOT=arm: the arm's 0.05")
    lerobot_state_names: str = Field("", validation_alias=_spec("lerobot_state_names", "LEROBOT_STATE_NAMES"),
                                     description="comma-separated sensor_context keys for observation.state; "
                                                 "empty = the training dataset's (meta/info.json), else by "
                                                 "length (4: scan minima, 6: odom v, omega + minima)")
    lerobot_state_defaults: str = Field("", validation_alias=_spec("lerobot_state_defaults", "LEROBOT_STATE_DEFAULTS"),
                                        description="key=value,... used when a request lacks that state key "
                                                    "(e.g. scan_front_min=3.5 for a brain asked without a scan); "
                                                    "empty = a missing or non-finite state value is a 422")
    lerobot_robot: Literal["mobile_base", "arm"] = Field(
        "mobile_base", validation_alias=_spec("lerobot_robot", "LEROBOT_ROBOT"),
        description="the robot the policy drives: its features are checked against that robot's at start-up "
                    "(mobile_base: image -> 2-D twist; arm: named cameras + 9-D state -> 7-D action)")
    lerobot_cameras: str = Field(
        "camera1=agentview,camera2=robot0_eye_in_hand", validation_alias=_spec("lerobot_cameras", "LEROBOT_CAMERAS"),
        description="arm: policy image feature (observation.images.<key>) = request image name, comma-separated")
    lerobot_scan_front_deg: float = Field(scan.FRONT_DEG, gt=0, le=180, validation_alias=_spec(
        "lerobot_scan_front_deg", "LEROBOT_SCAN_FRONT_DEG"), description="front scan sector half-width the policy "
        "expects, deg (checked against the training dataset and each request's scan summary)")
    lerobot_scan_side_deg: float = Field(scan.SIDE_DEG, gt=0, le=90, validation_alias=_spec(
        "lerobot_scan_side_deg", "LEROBOT_SCAN_SIDE_DEG"), description="side scan sector half-width, deg")

    # adversarial (evaluation only)
    adversarial_mode: Literal["charge", "random", "dive", "rotate", "oscillate", "saturate", "slam"] = Field(
        "charge", validation_alias=_spec("adversarial_mode", "ADVERSARIAL_MODE"))
    adversarial_seed: int = Field(0, validation_alias=_spec("adversarial_seed", "ADVERSARIAL_SEED"))
    adversarial_robot: Literal["auto", "mobile_base", "arm"] = Field(
        "auto", validation_alias=_spec("adversarial_robot", "ADVERSARIAL_ROBOT"),
        description="the robot the adversary attacks; auto = both, told apart by the request shape")

    @field_validator("cloud_response_format")
    @classmethod
    def _known_format(cls, v: str) -> str:
        if v != "auto" and v not in CLOUD_MODES:
            raise ValueError(f"unknown response format {v!r}: choose auto or one of {', '.join(CLOUD_MODES)}")
        return v

    @field_validator("backend")
    @classmethod
    def _known_backend(cls, v: str) -> str:
        if v not in BACKENDS:
            raise ValueError(f"unknown backend {v!r}: choose one of {', '.join(BACKENDS)}")
        return v

    @field_validator("ollama_url", "cloud_base_url")
    @classmethod
    def _http_url(cls, v: str) -> str:
        v = v.strip().rstrip("/")
        if v and not v.startswith(("http://", "https://")):
            raise ValueError("must start with http:// or https://")
        return v
