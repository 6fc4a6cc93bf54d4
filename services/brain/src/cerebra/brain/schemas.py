"""The /act wire format (docs/CONTRACTS.md, "Brain HTTP API") and the OpenAPI operation built from it.

`/act` is served by an ASGI fast path (cerebra.brain.app), not a FastAPI route, so its OpenAPI
operation is generated here from the same models the handler validates with.
"""

from __future__ import annotations

from typing import Annotated, Any

from pydantic import BaseModel, ConfigDict, Field

from cerebra.common.arm import ARM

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


IMAGE_ERROR = ("present when an image is schema-valid base64 but its pixels cannot be used (not a JPEG or PNG, "
               "corrupt, undecodable, over the pixel limit): the action is then the zero action, not a decision, "
               "and this says why (the cerebellum counts the answer as bad_image and does not act on it)")


class ActionModel(BaseModel):
    linear_x: float
    angular_z: float


class DoneModel(BaseModel):
    reason: str = Field(description="why the brain says the task is done, e.g. 'target 0.24 m ahead'")


class ActResponse(BaseModel):
    action: ActionModel
    model: str
    raw: str
    latency_ms: float
    actions: list[ActionModel] | None = None
    action_dt_s: float | None = None
    done: DoneModel | None = Field(None, description="present when the brain says the instruction is carried out; "
                                   "the cerebellum then ends the task `succeeded` and stops the robot")
    progress: str | None = Field(None, description="what the brain is doing, for the task's feedback")
    state_defaults: list[str] | None = Field(
        None, description="observation.state keys filled from LEROBOT_STATE_DEFAULTS (lerobot backend)")
    debug: dict[str, Any] | None = Field(
        None, description="what a mapping brain thinks (nav: map, path, target, pose, mode); the cerebellum "
                          "keeps it for GetBrainDebug")
    image_error: str | None = Field(None, description=IMAGE_ERROR)


STATE_DIM = len(ARM.state_names)


class ArmActRequest(BaseModel):
    model_config = ConfigDict(extra="ignore", strict=True, json_schema_extra={"examples": [
        {"instruction": "lift the red cube", "images": {name: EXAMPLE_IMAGE_B64 for name in ARM.camera_names},
         "state": [0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.02, -0.02], "state_names": list(ARM.state_names)}]})

    instruction: str = Field(min_length=1, pattern=NON_BLANK, description="natural-language instruction")
    images: dict[str, Annotated[str, Field(min_length=4, pattern=BASE64)]] = Field(
        min_length=1, description=f"camera name ({', '.join(ARM.camera_names)}) -> base64 JPEG or PNG",
        json_schema_extra={"propertyNames": {"enum": list(ARM.camera_names)}})
    state: list[float] = Field(min_length=STATE_DIM, max_length=STATE_DIM,
                               description=f"the arm state: {', '.join(ARM.state_names)}")
    state_names: list[str] | None = Field(None, description="the names of `state`, in order (checked if given)",
                                          json_schema_extra={"anyOf": [{"const": list(ARM.state_names)},
                                                                       {"type": "null"}]})
    timestamp: float | None = Field(None, description="unix time the images were taken (informational)")


class VectorModel(BaseModel):
    values: list[float] = Field(description=f"{', '.join(ARM.action_names)} in [-1, 1]")


class ArmActResponse(BaseModel):
    action: VectorModel
    actions: list[VectorModel]
    action_dt_s: float
    model: str
    raw: str
    latency_ms: float
    images_used: bool | None = Field(
        None, description="false when this brain's answers never depend on the pixels (the adversarial "
        "backend): the cerebellum then stops having frames rendered for it and sends the latest it has")
    image_error: str | None = Field(None, description=IMAGE_ERROR)


class ErrorResponse(BaseModel):
    detail: Any = Field(description="what was wrong: a message, or a list of schema errors (422)")


ERRORS = {
    400: "not strict base64 (outside the schema's pattern); an image whose pixels cannot be used is answered "
         "200 with image_error",
    405: "method not allowed (POST only)",
    408: "the body did not arrive in time",
    413: "body over the limit",
    422: "not the request schema, sensor_context unusable by the backend, or arm images/state that do not fit the policy",
    502: "the backend failed or its output is not an action",
    503: "loading, overloaded or upstream unavailable (Retry-After)",
    504: "upstream timeout",
}
RETRY_AFTER = {"Retry-After": {"description": "seconds to wait", "schema": {"type": "integer", "minimum": 1}}}


# The request and answer models of each robot a brain may serve (Policy.robots).
SHAPES: dict[str, tuple[type[BaseModel], type[BaseModel]]] = {
    "mobile_base": (ActRequest, ActResponse), ARM.kind: (ArmActRequest, ArmActResponse)}


def act_operation(components: dict[str, Any], robots: tuple[str, ...] = ("mobile_base",)) -> dict[str, Any]:
    """The OpenAPI path item of POST /act for a brain serving `robots`; model schemas are added to `components`."""
    ref = "#/components/schemas/{model}"
    models: list[type[BaseModel]] = [m for robot in robots for m in SHAPES[robot]]
    models.append(ErrorResponse)
    for model in models:
        schema = model.model_json_schema(ref_template=ref)
        components.update(schema.pop("$defs", {}))
        components[model.__name__] = schema

    def content(*names: str) -> dict[str, Any]:
        refs = [{"$ref": ref.format(model=name)} for name in names]
        return {"application/json": {"schema": refs[0] if len(refs) == 1 else {"anyOf": refs}}}

    requests = [SHAPES[r][0].__name__ for r in robots]
    answers = [SHAPES[r][1].__name__ for r in robots]
    responses: dict[str, Any] = {"200": {"description": "an action, or a chunk of actions",
                                         "content": content(*answers)}}
    for status, why in ERRORS.items():
        responses[str(status)] = {"description": why, "content": content("ErrorResponse")}
        if status == 503:
            responses[str(status)]["headers"] = RETRY_AFTER
    what = " or ".join({"mobile_base": "one camera image + an instruction -> a velocity command",
                        ARM.kind: "named camera images + the arm state + an instruction -> 7-D arm actions"}[r]
                       for r in robots)
    return {"post": {"summary": "Act", "operationId": "act",
                     "description": f"{what[0].upper()}{what[1:]} (or a chunk of them).",
                     "requestBody": {"required": True, "content": content(*requests)},
                     "responses": responses}}
