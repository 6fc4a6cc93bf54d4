"""The gateway's FastAPI app: instructions in, status and a live view out.

Every robot route exists twice: `/robots/{robot_id}/...` for a fleet and the
bare path (`/instruction`, `/status`, ...) for the default (or only) robot.
`create_app` only wires the parts: dependencies (`deps`), streams (`streams`),
routes (`routes`), middleware and error handlers.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
from collections.abc import AsyncIterator, Callable

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from fastapi.staticfiles import StaticFiles
from fastapi_offline import FastAPIOffline

from cerebra.gateway.context import GatewayContext
from cerebra.gateway.deps import Access, RobotLookup
from cerebra.gateway.middleware import MetricsMiddleware
from cerebra.gateway.models import validation_message
from cerebra.gateway.routes import STATIC_DIR, VERSION, alerts_router, ops_router, robot_router
from cerebra.gateway.settings import GatewaySettings
from cerebra.gateway.upstream import UpstreamError

__all__ = ["create_app"]
log = logging.getLogger("cerebra.gateway")
DESCRIPTION = ("Instructions in, status and a live view out. Robot routes exist as "
               "`/robots/{robot_id}/...` and, for the default robot, without the prefix.\n\n"
               "Every call is checked in this order, and the first failing check answers: "
               "**token** (401, when `GATEWAY_TOKEN` is set), **body size** (413 beyond `GATEWAY_MAX_BODY_BYTES`, "
               "answered from `Content-Length` before the body is read, or as soon as a chunked body exceeds "
               "it), **rate limit** (429, instructions only), **robot** (404 for an unknown id), **body** (400 "
               "when it is not text, 422 when it is not a valid instruction). A call refused by the token or "
               "size check uses up no rate-limit token; one refused by validation does.")


async def on_validation_error(_: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, RequestValidationError)
    errors = [{k: v for k, v in e.items() if k in ("loc", "msg", "type")} for e in exc.errors()]
    return JSONResponse(status_code=422, content={"detail": validation_message(errors), "errors": errors})


async def on_upstream_error(_: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, UpstreamError)
    code = 503 if exc.down else 422 if exc.code.name == "INVALID_ARGUMENT" else 502
    log.warning("%s", exc.message)
    return JSONResponse(status_code=code, content={"detail": exc.message, "upstream": exc.upstream,
                                                   "robot": exc.robot, "grpc_code": exc.code.name})


def _lifespan(ctx: GatewayContext) -> Callable[[FastAPI], contextlib.AbstractAsyncContextManager[None]]:
    @contextlib.asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        app.state.loop = asyncio.get_running_loop()
        for link in ctx.links.values():
            link.open()
        log.info("robots: %s (default %s)", ", ".join(
            f"{r.id}=cerebellum {r.cerebellum_addr}" + (f", sim {r.sim_addr}" if r.sim_addr else "")
            for r in ctx.settings.robot_list()), ctx.default_id)
        yield
        await asyncio.gather(*(link.close() for link in ctx.links.values()), return_exceptions=True)

    return lifespan


def create_app(settings: GatewaySettings) -> FastAPI:
    ctx = GatewayContext.build(settings)
    access = Access(settings, ctx.metrics, ctx.limiter)
    lookup = RobotLookup(ctx.links, ctx.default_id)

    app = FastAPIOffline(title="cerebra gateway", version=VERSION, lifespan=_lifespan(ctx), description=DESCRIPTION)
    app.state.settings, app.state.links, app.state.metrics = settings, ctx.links, ctx.metrics
    app.state.begin_shutdown = ctx.begin_shutdown
    app.add_middleware(MetricsMiddleware, metrics=ctx.metrics)
    app.add_exception_handler(RequestValidationError, on_validation_error)
    app.add_exception_handler(UpstreamError, on_upstream_error)

    app.include_router(robot_router(ctx, access, lookup.default_link), tags=["default robot"])
    app.include_router(robot_router(ctx, access, lookup.path_link), prefix="/robots/{robot_id}", tags=["robots"])
    app.include_router(alerts_router(ctx, access))
    app.include_router(ops_router(ctx, access))
    app.mount("/static", StaticFiles(directory=STATIC_DIR), name="static")
    ctx.metrics.init_robot_labels((r.id, bool(r.sim_addr)) for r in settings.robot_list())
    ctx.metrics.init_route_labels(_route_labels(app))
    return app


def _route_labels(app: FastAPI) -> list[tuple[str, str, int]]:
    """(method, template, success code) of every documented route, as the metrics middleware labels them."""
    return [(method.upper(), path, min(int(c) for c in op["responses"] if c.startswith("2")))
            for path, ops in app.openapi()["paths"].items() for method, op in ops.items()]
