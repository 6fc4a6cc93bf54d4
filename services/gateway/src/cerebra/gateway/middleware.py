"""Pure ASGI middleware of the gateway (streams pass through untouched)."""

from __future__ import annotations

import time
from collections.abc import Awaitable, Callable, MutableMapping
from typing import Any

from cerebra.gateway.metrics import GatewayMetrics

Scope = MutableMapping[str, Any]
Message = MutableMapping[str, Any]
Receive = Callable[[], Awaitable[Message]]
Send = Callable[[Message], Awaitable[None]]
ASGIApp = Callable[[Scope, Receive, Send], Awaitable[None]]


def route_label(scope: Scope) -> str:
    """The route template of a served request, e.g. `/robots/{robot_id}/status`; `unmatched` if none."""
    path = scope.get("path", "")
    route = getattr(scope.get("route"), "path", None)
    if route is not None and path.startswith("/robots/") and not route.startswith("/robots"):
        route = "/robots/{robot_id}" + route  # routes of an included router carry no prefix
    if route is None:
        route = "/static" if path.startswith("/static/") else "unmatched"
    return str(route)


class MetricsMiddleware:
    """Counts every HTTP request by route template and status code, and times the non-streaming ones."""

    def __init__(self, app: ASGIApp, metrics: GatewayMetrics) -> None:
        self.app, self.metrics = app, metrics

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        start = time.monotonic()
        code = 500

        async def _send(msg: Message) -> None:
            nonlocal code
            if msg["type"] == "http.response.start":
                code = msg["status"]
            await send(msg)

        try:
            await self.app(scope, receive, _send)
        finally:
            route = route_label(scope)
            self.metrics.requests.labels(scope["method"], route, str(code)).inc()
            if "stream" not in route and "mjpeg" not in route:
                self.metrics.request_seconds.labels(route).observe(time.monotonic() - start)
