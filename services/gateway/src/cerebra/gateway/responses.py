"""Error bodies and the OpenAPI `responses` of each route: every status code a route can answer."""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, Field


class ErrorOut(BaseModel):
    detail: str = Field(description="what went wrong, readable")


class ValidationErrorItem(BaseModel):
    loc: list[str | int] = Field(description="where: body / query / path, then the field")
    msg: str
    type: str


class ValidationErrorOut(BaseModel):
    detail: str = Field(description="every problem in one readable line")
    errors: list[ValidationErrorItem]


class UpstreamErrorOut(BaseModel):
    detail: str = Field(description="names the robot, the upstream and its address")
    upstream: str | None = Field(default=None, description="cerebellum or sim")
    robot: str | None = None
    grpc_code: str | None = None


def _error(description: str, model: type[BaseModel] = ErrorOut, **extra: Any) -> dict[str, Any]:
    return {"description": description, "model": model, **extra}


UNAUTHORIZED = _error("missing or wrong bearer token (when GATEWAY_TOKEN is set; for reads only with "
                      "GATEWAY_TOKEN_READS)", headers={"WWW-Authenticate": {"schema": {"type": "string"}}})
TOO_LARGE = _error("body larger than GATEWAY_MAX_BODY_BYTES (checked before it is read)")
UNDECODABLE = _error("the body could not be decoded as text")
INVALID = _error("invalid request (body, query or path)", ValidationErrorOut)
NOT_FOUND = _error("unknown robot id, a robot without a sim has no live view, or it has no camera of that name")
RATE_LIMITED = _error("too many instructions from this client",
                      headers={"Retry-After": {"description": "seconds until the next instruction is allowed",
                                               "schema": {"type": "string"}}})
DOWN = _error("the cerebellum or sim is unreachable or did not answer in time", UpstreamErrorOut)
REFUSED = _error("the cerebellum (or sim) refused the call (its gRPC code is in the body)", UpstreamErrorOut)

# Every route of a robot router can answer these.
ROBOT_ROUTES: dict[int | str, dict[str, Any]] = {401: UNAUTHORIZED, 404: NOT_FOUND, 422: INVALID}
WRITE: dict[int | str, dict[str, Any]] = {413: TOO_LARGE, 502: REFUSED, 503: DOWN}
INSTRUCTION: dict[int | str, dict[str, Any]] = {**WRITE, 400: UNDECODABLE, 429: RATE_LIMITED}
READ: dict[int | str, dict[str, Any]] = {503: DOWN}
