"""Settings of the upstream checks and of the VLM backends' map image, read from the env beside
BrainSettings (CLOUD_* / OLLAMA_* / VLM_*)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, ValidationError
from pydantic_settings import BaseSettings, SettingsConfigDict

from cerebra.brain.policy import ConfigError

ImageCheck = Literal["refuse", "warn", "off"]


class _Checks(BaseSettings):
    image_check: ImageCheck = Field(default="refuse", description=(
        "at start-up, make sure the image reaches the model: refuse = exit 2 when it does not, "
        "warn = log an error and serve, off = do not check"))
    probe_interval_s: float = Field(default=1.0, gt=0, le=60, description="liveness probe period, s")
    probe_timeout_s: float = Field(default=2.0, gt=0, le=60, description="liveness probe timeout, s")


class CloudChecks(_Checks):
    """CLOUD_IMAGE_CHECK, CLOUD_PROBE_INTERVAL_S, CLOUD_PROBE_TIMEOUT_S."""

    model_config = SettingsConfigDict(env_prefix="CLOUD_", extra="ignore")


class OllamaChecks(_Checks):
    """OLLAMA_IMAGE_CHECK, OLLAMA_PROBE_INTERVAL_S, OLLAMA_PROBE_TIMEOUT_S, OLLAMA_RESPONSE_FORMAT."""

    model_config = SettingsConfigDict(env_prefix="OLLAMA_", extra="ignore")
    response_format: Literal["auto", "schema", "json", "none"] = Field(
        default="auto", description="auto: format = the JSON schema, falling back to format 'json', then none")


class MapImageSettings(BaseSettings):
    """VLM_MAP_IMAGE, VLM_MAP_IMAGE_PX, VLM_MAP_IMAGE_M (cloud, ollama, local-model)."""

    model_config = SettingsConfigDict(env_prefix="VLM_", extra="ignore")
    map_image: bool = Field(default=False, description=(
        "send a top-down map of the episode (built from sensor_context version 2) as a second image"))
    map_image_px: int = Field(default=128, ge=32, le=1024, description="the map image's width and height, pixels")
    map_image_m: float = Field(default=6.0, gt=0.5, le=10.0, description=(
        "metres the map image covers across, centred on the robot"))


def load_checks[T: BaseSettings](cls: type[T], prefix: str) -> T:
    """The settings, or ConfigError naming the env variable that is wrong."""
    try:
        return cls()
    except ValidationError as err:
        first = err.errors(include_url=False)[0]
        name = prefix + "_".join(str(p) for p in first["loc"]).upper()
        raise ConfigError(f"{name}: {first['msg']}") from None
