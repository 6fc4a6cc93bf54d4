"""Shared by the HTTP model backends (ollama, cloud): one sync client per backend, honest error mapping.

What a caller of /act sees of an upstream failure is a short generic message with the upstream's
status code; the upstream's own body (which may hold a traceback, file paths or our key) goes to
the brain's log only, scrubbed of the key.
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass
from typing import Any

import httpx

from cerebra.brain.policy import (
    BrainError,
    ModelOutputError,
    UpstreamError,
    UpstreamTimeoutError,
    UpstreamUnavailableError,
)

log = logging.getLogger("cerebra.brain.upstream")
LOGGED_BODY_CHARS = 2000


@dataclass(frozen=True)
class Reply:
    """One upstream answer: status, parsed JSON (None when the body is not JSON), body text, headers."""

    status: int
    data: Any
    text: str
    headers: dict[str, str]


def scrub(text: str, secret: str) -> str:
    return text.replace(secret, "***") if secret else text


def request(client: httpx.Client, method: str, url: str, who: str, body: dict[str, Any] | None = None,
            secret: str = "", headers: dict[str, str] | None = None, retry_after_s: float = 1.0) -> Reply:
    """One call. Timeouts -> UpstreamTimeoutError (504); no connection -> UpstreamUnavailableError (503)."""
    try:
        resp = client.request(method, url, json=body, headers=headers)
    except httpx.TimeoutException as err:
        if isinstance(err, httpx.ConnectTimeout):
            raise UpstreamUnavailableError(f"{who}: cannot reach the server (connect timeout)",
                                           retry_after_s) from None
        raise UpstreamTimeoutError(f"{who}: no answer within {client.timeout.read:g}s") from None
    except httpx.HTTPError as err:
        raise UpstreamUnavailableError(f"{who}: cannot reach the server ({type(err).__name__})",
                                       retry_after_s) from None
    text = scrub(resp.text, secret)
    try:
        data = resp.json()
    except (json.JSONDecodeError, ValueError):
        data = None
    return Reply(resp.status_code, data, text, {k.lower(): v for k, v in resp.headers.items()})


def post_json(client: httpx.Client, url: str, body: dict[str, Any], who: str, secret: str = "",
              headers: dict[str, str] | None = None, retry_after_s: float = 1.0) -> Reply:
    return request(client, "POST", url, who, body, secret, headers, retry_after_s)


def _retry_after(headers: dict[str, str], default: float) -> float:
    try:
        return max(0.0, float(headers.get("retry-after", "")))
    except ValueError:
        return default


def upstream_status_error(who: str, reply: Reply, default_retry_s: float = 1.0) -> BrainError:
    """A non-2xx answer from the model server as a short generic error; its body goes to the log."""
    log.warning("%s: upstream answered HTTP %d: %s", who, reply.status, reply.text[:LOGGED_BODY_CHARS])
    if reply.status == 429:
        return UpstreamUnavailableError(f"{who}: rate limited by the upstream (HTTP 429)",
                                        _retry_after(reply.headers, default_retry_s))
    if reply.status == 503:
        return UpstreamUnavailableError(f"{who}: the upstream is not ready (HTTP 503)",
                                        _retry_after(reply.headers, default_retry_s))
    hint = " (check the API key)" if reply.status in (401, 403) else ""
    return UpstreamError(f"{who}: the upstream answered HTTP {reply.status}{hint}")


def unparsable(who: str, detail: str, raw: str) -> ModelOutputError:
    """A 502 counted as a parse failure: the raw text goes to the log, not to the caller."""
    log.warning("%s: %s; raw text: %r", who, detail, raw[:LOGGED_BODY_CHARS])
    return ModelOutputError(f"{who}: {detail} (raw text in the brain's log)", "")

