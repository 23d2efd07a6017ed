"""The FastAPI app: wiring only (settings, middleware, routers, lifespan).

Run it with `python -m service` (or the `hairnet-serve` script: graceful drain on
SIGTERM, settings from `HAIRNET_*`), or `uvicorn service.app:app`.
"""

from __future__ import annotations

import gc
import logging
import sys
from contextlib import asynccontextmanager

from fastapi import FastAPI
from fastapi.middleware.cors import CORSMiddleware
from fastapi.staticfiles import StaticFiles

from hairnet.model_folder import ModelLoadError

from . import edge, error_answers
from .metrics import Metrics
from .middleware.stack import ServiceMiddleware, edge_admission
from .routers import health, interpolate, metrics, reconstruct
from .runtime import Runtime
from .schemas import InterpolateRequest
from .settings import Settings, get_settings

log = logging.getLogger("hairnet.service")
VERSION = "0.1.0"


@asynccontextmanager
async def lifespan(app: FastAPI):
    """Load and warm the model before serving; drain the queue on shutdown."""
    settings: Settings = app.state.settings
    try:
        app.state.runtime = await Runtime.start(settings, app.state.metrics)
    except ModelLoadError as e:
        log.critical("cannot start: %s", e)
        raise
    # What is loaded now (modules, compiled kernels, sessions) lives as long as the app:
    # out of the collector's sight, a full collection no longer walks it with every
    # thread stopped, the event loop's too (the stalls it made: docs/BENCHMARKS.md).
    gc.collect()
    gc.freeze()
    try:
        yield
    finally:
        gc.unfreeze()  # an app stopped in a longer-lived process (the tests) is collectable
        runtime = app.state.runtime
        if runtime is not None:
            await runtime.stop()


def _document_extra_schemas(app: FastAPI) -> None:
    """Add the schemas that routes reference by hand (the JSON body of /interpolate)."""
    build = app.openapi

    def openapi() -> dict:
        if app.openapi_schema is None:
            schema = build()
            extra = InterpolateRequest.model_json_schema(
                ref_template="#/components/schemas/{model}"
            )
            schema.setdefault("components", {}).setdefault("schemas", {})["InterpolateRequest"] = (
                extra
            )
            app.openapi_schema = schema
        return app.openapi_schema

    app.openapi = openapi


def create_app(settings: Settings | None = None) -> FastAPI:
    """A new app (tests build one per settings); the model loads in its lifespan."""
    settings = settings or get_settings()
    app = FastAPI(
        title="HairNet",
        version=VERSION,
        summary="Single-view 3D hair reconstruction (HairNet, ECCV 2018) over HTTP.",
        lifespan=lifespan,
    )
    app.state.settings = settings
    app.state.metrics = Metrics()
    app.state.runtime = None
    error_answers.install(app)
    app.add_middleware(ServiceMiddleware, fastapi_app=app)
    if settings.cors_origins:
        app.add_middleware(
            CORSMiddleware,
            allow_origins=settings.cors_origins,
            allow_methods=["GET", "POST"],
            allow_headers=["Content-Type", "X-API-Key", "Authorization"],
            expose_headers=[
                "X-Model-Version",
                "X-Strand-Count",
                "X-Latent",
                "X-Mirror-Latent",
                "Server-Timing",
                "Content-Disposition",
                "Retry-After",
            ],
            max_age=600,
        )
    for router in (health.router, reconstruct.router, interpolate.router, metrics.router):
        app.include_router(router)
    _document_extra_schemas(app)
    if settings.static_dir.is_dir():  # the web page (web/dist), when it has been built
        app.mount("/", StaticFiles(directory=settings.static_dir, html=True), name="web")
    else:

        @app.get("/", include_in_schema=False)
        async def index() -> dict:
            return {"service": "hairnet", "docs": "/docs", "openapi": "/openapi.json"}

    return app


def main() -> None:
    """Console entry point: serve with graceful drain (SIGTERM → 503 to new work, finish)."""
    import uvicorn

    logging.basicConfig(
        level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s: %(message)s"
    )
    settings = get_settings()
    application = create_app(settings)

    class DrainingServer(uvicorn.Server):
        def handle_exit(self, sig, frame) -> None:
            runtime = application.state.runtime
            if runtime is not None:
                runtime.draining = True
                runtime.ready = False
            super().handle_exit(sig, frame)

    config = uvicorn.Config(
        application,
        host=settings.host,
        port=settings.port,
        timeout_graceful_shutdown=int(settings.drain_timeout_s),
        log_level="info",
        access_log=False,
        **edge.uvicorn_options(settings, edge_admission(application)),  # service/edge.py
    )
    server = DrainingServer(config)
    server.run()
    if not server.started:
        sys.exit(3)


def __getattr__(name: str):
    """`service.app:app` (for uvicorn), built on first access from the environment."""
    if name == "app":
        globals()["app"] = create_app()
        return globals()["app"]
    raise AttributeError(name)
