"""`cerebra-gateway`: serve the API, the page, /metrics and /health with uvicorn."""

from __future__ import annotations

from collections.abc import Sequence
from types import FrameType
from typing import Any

import uvicorn

from cerebra.common.logs import setup_logging
from cerebra.common.settings import load_settings
from cerebra.common.shutdown import exit_zero_on_sigterm
from cerebra.gateway.app import create_app
from cerebra.gateway.exposure import start_problem
from cerebra.gateway.settings import GatewaySettings


def main(argv: Sequence[str] | None = None) -> int:
    settings = load_settings(GatewaySettings, argv, prog="cerebra-gateway")
    log = setup_logging("gateway", settings.log_level)
    level, why = start_problem(settings.host, settings.published, settings.token, settings.allow_no_token)
    if level == "error":
        log.error("%s", why)
        return 2
    if level == "warning":
        log.warning("%s", why)
    app = create_app(settings)
    shown = "127.0.0.1" if settings.host in ("0.0.0.0", "::") else settings.host
    log.info("serving on http://%s:%d/ (API docs at /docs)%s", shown, settings.port,
             ", token required for mutating calls" if settings.token else "")
    config = uvicorn.Config(app, host=settings.host, port=settings.port, log_level=settings.log_level.lower(),
                            access_log=settings.log_level == "DEBUG", timeout_graceful_shutdown=2, log_config=None,
                            **proxy_options(settings))
    exit_zero_on_sigterm()
    _GatewayServer(config, app).run()
    return 0


def proxy_options(settings: GatewaySettings) -> dict[str, Any]:
    """uvicorn's proxy-header options: believe X-Forwarded-* only from the configured proxies.

    uvicorn's defaults trust them from loopback, so anything on the same host (or a client of a
    port-forward) could claim any address and so get a fresh rate-limit bucket on every request.
    """
    if not settings.trusted_proxies:
        return {"proxy_headers": False}
    return {"proxy_headers": True, "forwarded_allow_ips": settings.trusted_proxies}


class _GatewayServer(uvicorn.Server):
    """uvicorn waits for open connections before stopping; tell the streams (SSE, MJPEG) to end first."""

    def __init__(self, config: uvicorn.Config, app: Any) -> None:
        super().__init__(config)
        self._app = app

    def handle_exit(self, sig: int, frame: FrameType | None) -> None:
        loop = getattr(self._app.state, "loop", None)
        if loop is not None:
            loop.call_soon_threadsafe(self._app.state.begin_shutdown)
        super().handle_exit(sig, frame)


if __name__ == "__main__":
    raise SystemExit(main())
