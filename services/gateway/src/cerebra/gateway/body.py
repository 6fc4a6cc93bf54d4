"""Request bodies read by a dependency, so the checks run in the documented order.

FastAPI reads a declared body before it runs any dependency: an unauthenticated client could
make the gateway read (and parse) a large body, and get 413/422 instead of 401. Routes here
declare no FastAPI body; their dependencies run as listed:

    auth (401) -> size (413, `read_limited`) -> rate limit (429) -> validation (400/422, `json_model`)

The schema of each body goes into OpenAPI through `request_body_doc`.
"""

from __future__ import annotations

import email.message
import json
from collections.abc import Awaitable, Callable
from typing import Any

from fastapi import HTTPException, Request
from fastapi.exceptions import RequestValidationError
from pydantic import BaseModel, ValidationError
from starlette.requests import ClientDisconnect

_BODY_KEY = "gateway_body"
CLIENT_GONE = 499   # nginx's "client closed request": what requests_total counts for a client gone mid-body


def too_large(limit: int) -> HTTPException:
    return HTTPException(413, f"request body larger than {limit} bytes (GATEWAY_MAX_BODY_BYTES)")


def declared_length(request: Request) -> int | None:
    value = request.headers.get("content-length")
    try:
        return int(value) if value is not None else None
    except ValueError:
        return None


def size_limit(limit: int) -> Callable[[Request], Awaitable[None]]:
    """Dependency: 413 when Content-Length says too much (nothing read), or once the chunks read exceed it."""

    async def read_limited(request: Request) -> None:
        declared = declared_length(request)
        if declared is not None and declared > limit:
            raise too_large(limit)
        chunks, size = [], 0
        try:
            async for chunk in request.stream():
                size += len(chunk)
                if size > limit:
                    raise too_large(limit)
                chunks.append(chunk)
        except ClientDisconnect:   # counted as status 499 (the client went away), no traceback
            raise HTTPException(CLIENT_GONE, "the client disconnected before its body arrived") from None
        request.scope[_BODY_KEY] = b"".join(chunks)

    return read_limited


def _is_json(content_type: str | None) -> bool:
    """Like FastAPI: no Content-Type, application/json or application/*+json."""
    if not content_type:
        return True
    msg = email.message.Message()
    msg["content-type"] = content_type
    sub = msg.get_content_subtype()
    return msg.get_content_maintype() == "application" and (sub == "json" or sub.endswith("+json"))


def decode_json(raw: bytes, content_type: str | None) -> Any:
    """The parsed body: None when empty, the raw bytes when not JSON (the model then refuses them);
    422 for malformed JSON, 400 for bytes that are not text at all."""
    if not raw:
        return None
    if not _is_json(content_type):
        return raw
    try:
        return json.loads(raw)
    except json.JSONDecodeError as err:
        raise RequestValidationError([{"type": "json_invalid", "loc": ("body", err.pos), "msg": "JSON decode error"}]
                                     ) from None
    except ValueError:  # UnicodeDecodeError: not UTF-8/16/32
        raise HTTPException(400, "the body could not be decoded as text (send UTF-8 JSON)") from None


def validate_model[M: BaseModel](model: type[M], data: Any) -> M:
    """`data` as `model`; RequestValidationError (422) with pydantic's errors located under `body`."""
    if data is None:
        raise RequestValidationError([{"type": "missing", "loc": ("body",), "msg": "Field required"}])
    if isinstance(data, bytes):
        raise RequestValidationError([{"type": "model_attributes_type", "loc": ("body",),
                                       "msg": "Input should be a valid dictionary or object"}])
    try:
        return model.model_validate(data)
    except ValidationError as err:
        raise RequestValidationError([{"type": e["type"], "loc": ("body", *e["loc"]), "msg": e["msg"]}
                                      for e in err.errors()]) from None


def json_model[M: BaseModel](model: type[M]) -> Callable[[Request], M]:
    """Dependency: the body read by `size_limit`, parsed and validated as `model`."""

    def parse(request: Request) -> M:
        raw = request.scope.get(_BODY_KEY, b"")
        return validate_model(model, decode_json(raw, request.headers.get("content-type")))

    return parse


def _inline_defs(node: Any, defs: dict[str, Any]) -> Any:
    """`node` with every `{"$ref": "#/$defs/X"}` replaced by X itself (the models here are not recursive)."""
    if isinstance(node, dict):
        ref = node.get("$ref")
        if isinstance(ref, str) and ref.startswith("#/$defs/"):
            return _inline_defs(defs[ref.removeprefix("#/$defs/")], defs)
        return {k: _inline_defs(v, defs) for k, v in node.items()}
    if isinstance(node, list):
        return [_inline_defs(v, defs) for v in node]
    return node


def request_body_doc(model: type[BaseModel]) -> dict[str, Any]:
    """`openapi_extra` documenting `model` as the route's required JSON body (self-contained schema)."""
    schema = model.model_json_schema()
    defs = schema.pop("$defs", {})
    return {"requestBody": {"required": True,
                            "content": {"application/json": {"schema": _inline_defs(schema, defs)}}}}
