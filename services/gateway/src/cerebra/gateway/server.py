"""`cerebra-gateway`: serve the API, the page, /metrics and /health with uvicorn."""

from __future__ import annotations

from collections.abc import Sequence

import uvicorn

from cerebra.common.logs import setup_logging
from cerebra.common.settings import load_settings
from cerebra.gateway.app import create_app
from cerebra.gateway.settings import GatewaySettings


def main(argv: Sequence[str] | None = None) -> int:
    settings = load_settings(GatewaySettings, argv, prog="cerebra-gateway")
    log = setup_logging("gateway", settings.log_level)
    app = create_app(settings)
    shown = "127.0.0.1" if settings.host in ("0.0.0.0", "::") else settings.host
    log.info("serving on http://%s:%d/ (API docs at /docs)%s", shown, settings.port,
             ", token required for mutating calls" if settings.token else "")
    # Short graceful timeout: streams (SSE, MJPEG) never end by themselves.
    uvicorn.run(app, host=settings.host, port=settings.port, log_level=settings.log_level.lower(),
                access_log=settings.log_level == "DEBUG", timeout_graceful_shutdown=2, log_config=None)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
