"""The FastAPI application: routers, error handlers and OpenAPI metadata."""

from __future__ import annotations

import gc
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

from fastapi import FastAPI

from api.body_limit import BodyLimit
from api.dashboard.install import install_dashboard
from api.errors import install_error_handlers
from api.prometheus import RequestTimer
from api.routers import areas, bundles, health, jobs, logs, maps, prometheus, uploads
from api.security_headers import SecurityHeaders

DESCRIPTION = """Fleetcast turns drive logs of a geo-fenced area into evaluated, versioned trajectory-prediction
model bundles. Authenticate with `Authorization: Bearer <API key>`. Every error answers with
`{"error", "message", "where"}`. Log and map formats: docs/log-format.md and docs/map-format.md."""


@asynccontextmanager
async def _lifespan(_app: FastAPI) -> AsyncIterator[None]:
    # What the API loaded to start (routes, schemas, mappers: ~175k objects) lives as long as the
    # process, yet every full garbage collection scans it again: ~90 ms holding the GIL, every few
    # seconds while uploads and polls allocate, and that pause was the tail of status latency. Frozen,
    # collections scan only what requests allocate.
    gc.collect()
    gc.freeze()
    yield


def create_app() -> FastAPI:
    app = FastAPI(title="Fleetcast API", version="1", description=DESCRIPTION, lifespan=_lifespan)
    install_error_handlers(app)
    app.add_middleware(BodyLimit)
    app.add_middleware(SecurityHeaders)
    app.add_middleware(RequestTimer)
    for module in (health, prometheus, areas, maps, logs, uploads, bundles):
        for name in ("router", "upload_router", "area_router", "keys_router"):
            if hasattr(module, name):
                app.include_router(getattr(module, name))
    app.include_router(jobs.area_router)
    app.include_router(jobs.router)
    install_dashboard(app)
    return app


app = create_app()
