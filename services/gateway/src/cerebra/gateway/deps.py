"""FastAPI dependencies: bearer-token checks, the instruction rate limit and robot lookup.

No `from __future__ import annotations`: FastAPI must read the local `path_link` annotation itself.
"""

from typing import Annotated

from fastapi import HTTPException, Path, Query, Request

from cerebra.gateway.exposure import alerts_credential
from cerebra.gateway.metrics import GatewayMetrics
from cerebra.gateway.security import RateLimiter, retry_after_header, token_matches
from cerebra.gateway.settings import GatewaySettings
from cerebra.gateway.upstream import RobotLink

AUTH_HELP = "missing or wrong bearer token (send 'Authorization: Bearer <GATEWAY_TOKEN>')"
TokenQuery = Annotated[str | None, Query(description="token for reads when headers cannot be sent "
                                                     "(EventSource, <img>)")]


class Access:
    """Who may call what: the write token, the optional read token, the per-client rate limit."""

    def __init__(self, settings: GatewaySettings, metrics: GatewayMetrics, limiter: RateLimiter) -> None:
        self.settings, self.metrics, self.limiter = settings, metrics, limiter
        self.alerts_credential = alerts_credential(settings.alerts_token, settings.alerts_token_file, settings.token)

    def _check(self, request: Request, query_token: str | None = None) -> None:
        if not self.settings.token:
            return
        if not token_matches(self.settings.token, request.headers.get("authorization"), query_token):
            self.metrics.auth_failures.inc()
            raise HTTPException(401, AUTH_HELP, headers={"WWW-Authenticate": "Bearer"})

    def require_write(self, request: Request) -> None:
        self._check(request)

    def require_alerts(self, request: Request) -> None:
        """The webhook's own credential (exposure.alerts_credential); with none configured it refuses
        every call, so no one can fill the alert list when the gateway has no token."""
        expected = self.alerts_credential
        if not expected:
            self.metrics.auth_failures.inc()
            raise HTTPException(401, "the alert webhook needs a credential: set GATEWAY_ALERTS_TOKEN (or "
                                     "GATEWAY_ALERTS_TOKEN_FILE, or GATEWAY_TOKEN) and give Alertmanager the same",
                                headers={"WWW-Authenticate": "Bearer"})
        if not token_matches(expected, request.headers.get("authorization")):
            self.metrics.auth_failures.inc()
            raise HTTPException(401, "missing or wrong bearer credential for the alert webhook",
                                headers={"WWW-Authenticate": "Bearer"})

    def require_read(self, request: Request, token: TokenQuery = None) -> None:
        if self.settings.token_reads:
            self._check(request, token)

    def rate_limit(self, request: Request) -> None:
        key = request.client.host if request.client else "?"
        wait = self.limiter.acquire(key)
        if wait > 0:
            self.metrics.rate_limited.inc()
            s = self.settings
            raise HTTPException(429, f"too many instructions: at most {s.rate_limit_per_min:g} a minute "
                                     f"(burst {s.rate_limit_burst}); retry in {wait:.1f} s",
                                headers={"Retry-After": retry_after_header(wait)})


class RobotLookup:
    """The robot a request addresses: the default one (bare paths) or `/robots/{robot_id}`."""

    def __init__(self, links: dict[str, RobotLink], default_id: str) -> None:
        self.links, self.default_id = links, default_id
        ids = sorted(links)

        def path_link(robot_id: Annotated[str, Path(description="robot id (see GET /robots)",
                                                    examples=ids)]) -> RobotLink:
            return self.link(robot_id)

        self.path_link = path_link  # its OpenAPI parameter lists this gateway's robot ids as examples

    def default_link(self) -> RobotLink:
        return self.links[self.default_id]

    def link(self, robot_id: str) -> RobotLink:
        link = self.links.get(robot_id)
        if link is None:
            raise HTTPException(404, f"unknown robot {robot_id!r}; known robots: {sorted(self.links)}")
        return link
