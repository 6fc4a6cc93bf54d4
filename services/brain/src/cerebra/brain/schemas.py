"""The /act wire format (docs/CONTRACTS.md, "Brain HTTP API") and the OpenAPI operation built from it.

`/act` is served by an ASGI fast path (cerebra.brain.app), not a FastAPI route, so its OpenAPI
operation is generated here from the same models the handler validates with.
"""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, ConfigDict, Field

# At least one non-whitespace character: an instruction of blanks says nothing.
NON_BLANK = r"\S"
# Strict base64 (what imaging.b64_to_bytes accepts), optionally behind a data: URL prefix.
BASE64 = r"^(data:[^,]*,)?(?:[A-Za-z0-9+/]{4})*(?:[A-Za-z0-9+/]{2}==|[A-Za-z0-9+/]{3}=|[A-Za-z0-9+/]{4})$"


# A 2x2 grey PNG: the smallest image the documentation's example can carry.
EXAMPLE_IMAGE_B64 = "iVBORw0KGgoAAAANSUhEUgAAAAIAAAACCAIAAAD91JpzAAAAFklEQVQIHWNsaGhgYGBgbGhoYGBgAAAZowMDsWXKdgAAAABJRU5ErkJggg=="


class ActRequest(BaseModel):
    model_config = ConfigDict(extra="ignore", strict=True, json_schema_extra={"examples": [
        {"instruction": "go to the white cylinder", "image_b64": EXAMPLE_IMAGE_B64,
         "sensor_context": {"source": "laser_scan", "scan": {"ok": True, "front_min_m": 1.2}}}]})

    instruction: str = Field(min_length=1, pattern=NON_BLANK, description="natural-language instruction")
    image_b64: str = Field(min_length=4, pattern=BASE64,
                           description="base64 JPEG or PNG (a data:image/...;base64, prefix is accepted)")
    timestamp: float | None = Field(None, description="unix time the image was taken (informational)")
    sensor_context: dict[str, Any] | None = Field(
        None, description='{"source": "laser_scan", "scan": {...summary}, "odom": {"v", "omega"}}')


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
    state_defaults: list[str] | None = Field(
        None, description="observation.state keys filled from LEROBOT_STATE_DEFAULTS (lerobot backend)")


class ErrorResponse(BaseModel):
    detail: Any = Field(description="what was wrong: a message, or a list of schema errors (422)")


ERRORS = {
    400: "bad base64, not a JPEG or PNG, undecodable, or over the pixel limit",
    405: "method not allowed (POST only)",
    408: "the body did not arrive in time",
    413: "body over the limit",
    422: "not the request schema, or sensor_context unusable by the backend",
    502: "the backend failed or its output is not an action",
    503: "loading, overloaded or upstream unavailable (Retry-After)",
    504: "upstream timeout",
}
RETRY_AFTER = {"Retry-After": {"description": "seconds to wait", "schema": {"type": "integer", "minimum": 1}}}


def act_operation(components: dict[str, Any]) -> dict[str, Any]:
    """The OpenAPI path item of POST /act; model schemas are added to `components`."""
    ref = "#/components/schemas/{model}"
    for model in (ActRequest, ActResponse, ErrorResponse):
        schema = model.model_json_schema(ref_template=ref)
        components.update(schema.pop("$defs", {}))
        components[model.__name__] = schema

    def content(name: str) -> dict[str, Any]:
        return {"application/json": {"schema": {"$ref": ref.format(model=name)}}}

    responses: dict[str, Any] = {"200": {"description": "an action, or a chunk of actions",
                                         "content": content("ActResponse")}}
    for status, why in ERRORS.items():
        responses[str(status)] = {"description": why, "content": content("ErrorResponse")}
        if status == 503:
            responses[str(status)]["headers"] = RETRY_AFTER
    return {"post": {"summary": "Act", "operationId": "act",
                     "description": "One camera image + an instruction -> a velocity command or a chunk of them.",
                     "requestBody": {"required": True, "content": content("ActRequest")},
                     "responses": responses}}
