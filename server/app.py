"""The application factory: `create_app(settings)` builds a fresh app (tests make their own)."""

from __future__ import annotations

import gc
from collections.abc import AsyncIterator
from contextlib import AsyncExitStack, asynccontextmanager
from typing import Any

from fastapi import APIRouter, FastAPI, Request
from fastapi._body_limit import AppBodyLimitMiddleware
from fastapi.exceptions import RequestValidationError
from fastapi.middleware.asyncexitstack import AsyncExitStackMiddleware
from fastapi.responses import JSONResponse
from fastapi.routing import APIRoute
from fastapi.telemetry import TelemetryConfig
from fastapi.telemetry._asgi import ExceptionTelemetryMiddleware
from starlette.routing import BaseRoute, Mount, Route, Router, WebSocketRoute
from starlette.types import ASGIApp

from server.accounts.revoking import watch_credentials
from server.accounts.router import router as accounts_router
from server.admin import hasher_for
from server.classes.router import router as classes_router
from server.core.change_events import ChangeFeed, RowFollowers
from server.core.database import Database
from server.core.errors import ERROR_RESPONSES, install_error_handlers
from server.core.files import private_data_dir
from server.core.guards import BodyLimitMiddleware, SecurityHeadersMiddleware
from server.core.metrics import Metrics, MetricsMiddleware
from server.core.redact import install_log_redaction
from server.core.routing import index_routes
from server.core.settings import Settings
from server.deps import UnitOfWorkRoute
from server.exposed import install_exposed
from server.link.bus import bus_from_url
from server.link.hub import Hub
from server.link.router import router as link_router
from server.missions.router import router as missions_router
from server.objectives.recorder import PoseRecorder
from server.objectives.router import router as objectives_router
from server.rovers.router import router as rovers_router
from server.runs.picture_recorder import PictureRecorder
from server.runs.pictures import PictureStore
from server.runs.router import router as runs_router
from server.runtime import Runtime
from server.teamsim_host.host import TeamsimHost
from server.web import mount_web
from server.yards.router import router as yards_router
from server.yards.service import sync_shipped_yards

# matched in this order, one route after another: the busiest come first (a run page polls
# its messages, on the link's router; the missions and runs views load the mission list),
# which saves a request to them about a fifth of its time. The web's files come after all.
API_ROUTERS = [
    link_router,  # the websockets and the REST side of the delay lines
    missions_router,
    runs_router,
    accounts_router,
    classes_router,
    yards_router,
    rovers_router,
    objectives_router,
]


# the app's metrics are its own (Prometheus, `server.core.metrics`). FastAPI's OpenTelemetry
# hooks, left on, ask on every request whether a provider is configured: three lookups in
# `os.environ` and three provider calls a request, for a tracer nobody configures
NO_TELEMETRY: TelemetryConfig = {
    "tracing": False,
    "metrics": False,
    "logs": False,
    "operation_spans": False,
}


class MarsYardApp(FastAPI):
    """FastAPI, less the layers of its middleware that have nothing to do on this app's
    requests (each a coroutine a request): OpenTelemetry's exception hook (telemetry is off,
    `NO_TELEMETRY`), the app-wide body limit (none: `BodyLimitMiddleware` is the app's), and
    the exit stack FastAPI's handler closes a form's files on, which every route of the app
    opens itself where FastAPI's handler answers (`UnitOfWorkRoute`)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(telemetry=NO_TELEMETRY, **kwargs)

    def build_middleware_stack(self) -> ASGIApp:
        stack = super().build_middleware_stack()
        layer: Any = stack  # (each layer holds the next as its `app`)
        while (inner := getattr(layer, "app", None)) is not None and inner is not self.router:
            if self._idle(inner):
                layer.app = inner.app  # (its own app in its place)
            else:
                layer = inner
        return stack

    def _idle(self, layer: object) -> bool:
        if isinstance(layer, ExceptionTelemetryMiddleware):
            return True
        if isinstance(layer, AppBodyLimitMiddleware):  # (it answers for routes' own limits)
            return self.max_body_size is None and not any(
                getattr(route, "max_body_size", None) for route in self.routes
            )
        if isinstance(layer, AsyncExitStackMiddleware):
            return all(_opens_its_file_stack(route) for route in self.routes)
        return False


def _opens_its_file_stack(route: BaseRoute) -> bool:
    """Whether a request to `route` has no need of FastAPI's file stack middleware: where
    FastAPI's handler answers under it, the route opened the stack itself."""
    if isinstance(route, APIRoute):
        return isinstance(route, UnitOfWorkRoute)
    if isinstance(route, Mount):  # (a sub-app has its own middleware; a router does not)
        return not isinstance(route.app, Router)
    # a websocket, a plain Starlette endpoint; not an included router's routes
    return isinstance(route, Route | WebSocketRoute)


def create_app(settings: Settings | None = None) -> FastAPI:
    settings = settings or Settings()
    install_log_redaction()
    runtime = Runtime(settings=settings, metrics=Metrics(), hasher=hasher_for(settings))

    @asynccontextmanager
    async def lifespan(_app: FastAPI) -> AsyncIterator[None]:
        # each part starts after what it uses and stops before it (the stack unwinds)
        async with AsyncExitStack() as stack:
            private_data_dir(settings)
            db = runtime.db = Database(
                settings.resolved_database_url, sqlite_synchronous=settings.sqlite_synchronous
            )
            stack.push_async_callback(db.dispose)
            # a commit that changed a user or a credential tells `revocations`
            watch_credentials(db, runtime.revocations)
            await sync_shipped_yards(db)
            # in-process, or Redis across processes (`bus_url`); the hub starts and stops it
            bus = runtime.bus = bus_from_url(settings.bus_url)
            # from here on, what a commit changes is an event on the bus (see change_events)
            runtime.change_feed = ChangeFeed(db, bus)
            stack.callback(runtime.change_feed.close)
            # an open socket follows its rover, or its run's mission: re-checked when it changes
            runtime.row_followers = RowFollowers(bus, ("missions", "rovers"))
            stack.callback(runtime.row_followers.close)
            runtime.hub = Hub(db, settings, bus)
            await runtime.hub.start()
            stack.push_async_callback(runtime.hub.stop)
            # a logout or role change here reaches the sockets of every process
            stack.callback(runtime.revocations.connect(bus))
            # a worker process per active teamsim run, on the link's hub
            runtime.teamsim_host = TeamsimHost(
                db, runtime.hub, runtime.teamsim_config, fallback_s=settings.changes_fallback_s
            )
            await runtime.teamsim_host.start()
            stack.push_async_callback(runtime.teamsim_host.stop)
            # records the poses of runs for their objectives, on the hub
            runtime.pose_recorder = PoseRecorder(db, runtime.hub, runtime.recorder_config)
            await runtime.pose_recorder.start()
            stack.push_async_callback(runtime.pose_recorder.stop)
            # keeps the pictures runs take (under the data directory), on the hub
            runtime.picture_store = PictureStore(
                settings.data_dir / "pictures", runtime.picture_limits
            )
            runtime.picture_recorder = PictureRecorder(db, runtime.hub, runtime.picture_store)
            await runtime.picture_recorder.start()
            stack.push_async_callback(runtime.picture_recorder.stop)
            if settings.gc_freeze_on_start:
                gc.collect()
                gc.freeze()
            runtime.running = True
            stack.callback(setattr, runtime, "running", False)
            yield

    app = MarsYardApp(
        title="Mars Yard",
        version="0.1.0",
        description="Remote rover missions for schools: accounts, yards, rovers, missions, runs.",
        # "login" serves them below, behind a login
        openapi_url="/api/openapi.json" if settings.exposure("api_docs") == "public" else None,
        docs_url="/api/docs" if settings.exposure("api_docs") == "public" else None,
        redoc_url=None,
        lifespan=lifespan,
    )
    app.state.runtime = runtime
    app.router.route_class = UnitOfWorkRoute  # (the routes of `app.get` and the like)
    index_routes(app.router)  # a request tries only the routes its path may match
    metrics = runtime.metrics
    install_error_handlers(app)
    _install_validation_handler(app)
    # each added wraps those added before it: the safety headers, around the metrics, around
    # the body limit. So a body refused with 413 is counted (a 413 sent from under the
    # metrics), and the metrics count the status the client got, not the answer the limit
    # dropped (a chunked body's route answers too, once cut off, but that answer is not sent)
    app.add_middleware(BodyLimitMiddleware, limit=settings.max_body_bytes)
    app.add_middleware(MetricsMiddleware, metrics=metrics)
    app.add_middleware(SecurityHeadersMiddleware)
    _add_routes(app, API_ROUTERS)

    @app.get("/healthz", include_in_schema=False)
    async def healthz() -> dict[str, str]:
        return {"status": "ok"}

    install_exposed(app, settings, metrics)

    mount_web(app)  # last, so that every API and websocket route above wins over the files
    return app


def _add_routes(app: FastAPI, routers: list[APIRouter]) -> None:
    """Every route of `routers` in the app's own table, in order, with the error responses
    in its OpenAPI entry. (Not `include_router`: FastAPI keeps an included router as one
    entry that matches a request by trying its routes, then tries them again to handle it;
    one flat table tries each route once.)"""
    for router in routers:
        for route in router.routes:
            if isinstance(route, APIRoute):
                app.router.routes.append(_with_error_responses(route))
            else:  # the link's websockets
                app.router.routes.append(route)


def _with_error_responses(route: APIRoute) -> APIRoute:
    """A copy of `route` whose OpenAPI entry lists `ERROR_RESPONSES` (the route's own win),
    whose request's unit of work ends with its handler (`UnitOfWorkRoute`)."""
    return UnitOfWorkRoute(
        route.path,
        route.endpoint,
        response_model=route.response_model,
        status_code=route.status_code,
        tags=route.tags,
        dependencies=route.dependencies,
        summary=route.summary,
        description=route.description,
        response_description=route.response_description,
        responses={**ERROR_RESPONSES, **route.responses},
        deprecated=route.deprecated,
        name=route.name,
        methods=route.methods,
        operation_id=route.operation_id,
        response_model_include=route.response_model_include,
        response_model_exclude=route.response_model_exclude,
        response_model_by_alias=route.response_model_by_alias,
        response_model_exclude_unset=route.response_model_exclude_unset,
        response_model_exclude_defaults=route.response_model_exclude_defaults,
        response_model_exclude_none=route.response_model_exclude_none,
        include_in_schema=route.include_in_schema,
        response_class=route.response_class,
        dependency_overrides_provider=route.dependency_overrides_provider,
        callbacks=route.callbacks,
        openapi_extra=route.openapi_extra,
        generate_unique_id_function=route.generate_unique_id_function,
        strict_content_type=route.strict_content_type,
    )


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
