"""Shared by the HTTP model backends (ollama, cloud): one sync client per backend, honest error mapping."""

from __future__ import annotations

import json
from typing import Any

import httpx

from cerebra.brain.policy import BrainError, ModelOutputError, UpstreamError, UpstreamTimeoutError


def scrub(text: str, secret: str) -> str:
    return text.replace(secret, "***") if secret else text


def post_json(client: httpx.Client, url: str, body: dict[str, Any], who: str, secret: str = "",
              headers: dict[str, str] | None = None) -> tuple[int, Any, str]:
    """(status, parsed JSON or None, text). Timeouts -> 504, connection failures -> 502."""
    try:
        resp = client.post(url, json=body, headers=headers)
    except httpx.TimeoutException:
        raise UpstreamTimeoutError(f"{who}: no answer within {client.timeout.read:g}s") from None
    except httpx.HTTPError as err:
        raise UpstreamError(f"{who}: cannot reach the server ({type(err).__name__})") from None
    text = resp.text
    try:
        data = resp.json()
    except (json.JSONDecodeError, ValueError):
        data = None
    return resp.status_code, data, scrub(text, secret)


def upstream_status_error(who: str, status: int, data: Any, text: str, secret: str = "") -> BrainError:
    """A non-2xx answer from the model server, with its short reason (never our key)."""
    reason = ""
    if isinstance(data, dict):
        err = data.get("error", data.get("detail", ""))
        reason = err.get("message", "") if isinstance(err, dict) else str(err)
    reason = scrub((reason or text).strip(), secret)[:300]
    if status == 429:
        e: BrainError = UpstreamError(f"{who}: rate limited (HTTP 429): {reason}")
        e.status = 503
        return e
    return UpstreamError(f"{who}: HTTP {status}: {reason}")


def model_text_error(who: str, raw: str) -> ModelOutputError:
    return ModelOutputError(f"{who}: the answer has no message text", raw)
