"""The application factory: `create_app(settings)` builds a fresh app (tests make their own)."""

from __future__ import annotations

import gc
from collections.abc import AsyncIterator
from contextlib import AsyncExitStack, asynccontextmanager

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse

from server.accounts.revoking import watch_credentials
from server.accounts.router import router as accounts_router
from server.admin import hasher_for
from server.classes.router import router as classes_router
from server.core.database import Database
from server.core.errors import ERROR_RESPONSES, install_error_handlers
from server.core.files import private_data_dir
from server.core.guards import BodyLimitMiddleware, SecurityHeadersMiddleware
from server.core.metrics import Metrics, MetricsMiddleware
from server.core.redact import install_log_redaction
from server.core.revocations import Revocations
from server.core.settings import Settings
from server.exposed import install_exposed
from server.link.install import install_link
from server.missions.router import router as missions_router
from server.objectives.install import install_objectives
from server.objectives.router import router as objectives_router
from server.rovers.router import router as rovers_router
from server.runs.router import router as runs_router
from server.teamsim_host.install import install_teamsim_host
from server.web import mount_web
from server.yards.router import router as yards_router
from server.yards.service import sync_shipped_yards

# matched in this order, one route after another: the busiest come first (the mission list,
# which the missions and runs views load; a run page polls its messages), which saves a
# request to them about a fifth of its time
API_ROUTERS = [
    missions_router,
    runs_router,
    accounts_router,
    classes_router,
    yards_router,
    rovers_router,
    objectives_router,
]


def create_app(settings: Settings | None = None) -> FastAPI:
    settings = settings or Settings()
    metrics = Metrics()
    install_log_redaction()

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        async with AsyncExitStack() as stack:
            private_data_dir(settings)
            app.state.db = Database(
                settings.resolved_database_url, sqlite_synchronous=settings.sqlite_synchronous
            )
            stack.push_async_callback(app.state.db.dispose)
            # a commit that changed a user or a credential tells `revocations`
            watch_credentials(app.state.db, app.state.revocations)
            await sync_shipped_yards(app.state.db)
            if settings.gc_freeze_on_start:
                gc.collect()
                gc.freeze()
            yield

    app = FastAPI(
        title="Mars Yard",
        version="0.1.0",
        description="Remote rover missions for schools: accounts, yards, rovers, missions, runs.",
        # "login" serves them below, behind a login
        openapi_url="/api/openapi.json" if settings.exposure("api_docs") == "public" else None,
        docs_url="/api/docs" if settings.exposure("api_docs") == "public" else None,
        redoc_url=None,
        lifespan=lifespan,
    )
    app.state.settings = settings
    app.state.metrics = metrics
    app.state.revocations = Revocations()
    app.state.hasher = hasher_for(settings)
    install_error_handlers(app)
    _install_validation_handler(app)
    app.add_middleware(MetricsMiddleware, metrics=metrics)
    app.add_middleware(BodyLimitMiddleware, limit=settings.max_body_bytes)
    app.add_middleware(SecurityHeadersMiddleware)
    for router in API_ROUTERS:
        app.include_router(router, responses=ERROR_RESPONSES)
    install_link(app)  # the link's websockets and routes; its hub starts in the lifespan
    install_teamsim_host(app)  # a worker process per active teamsim run, on the link's hub
    install_objectives(app)  # records the poses of runs for their objectives, on the hub

    @app.get("/healthz", include_in_schema=False)
    async def healthz() -> dict[str, str]:
        return {"status": "ok"}

    install_exposed(app, metrics)

    mount_web(app)  # last, so that every API and websocket route above wins over the files
    return app


def _install_validation_handler(app: FastAPI) -> None:
    """422 with `detail` as a list naming each field (`loc`) and what is wrong (`msg`)."""

    async def handle(request: Request, exc: Exception) -> JSONResponse:
        assert isinstance(exc, RequestValidationError)
        errors = [
            {"loc": list(err.get("loc", ())), "msg": err.get("msg", ""), "type": err.get("type")}
            for err in exc.errors()
        ]
        return JSONResponse(status_code=422, content={"detail": errors})

    app.add_exception_handler(RequestValidationError, handle)
