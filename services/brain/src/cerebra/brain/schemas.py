"""The /act wire format (SPEC section 3)."""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, ConfigDict, Field


class ActRequest(BaseModel):
    model_config = ConfigDict(extra="ignore")

    instruction: str = Field(description="natural-language instruction")
    image_b64: str = Field(description="base64 JPEG (PNG also accepted)")
    timestamp: float | None = Field(None, description="unix time the image was taken (informational)")
    sensor_context: dict[str, Any] | None = Field(None, description='{"source": "laser_scan", "scan": {...summary}}')


class ActionModel(BaseModel):
    linear_x: float
    angular_z: float


class ActResponse(BaseModel):
    action: ActionModel
    model: str
    raw: str
    latency_ms: float
    actions: list[ActionModel] | None = None
    action_dt_s: float | None = None
