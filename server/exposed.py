"""/metrics and the API docs as the settings say: public, behind a login, or off.

Production turns both off unless `MARSYARD_API_DOCS` / `MARSYARD_METRICS_ACCESS` say
otherwise; "login" asks any signed-in user for the docs and an administrator for the metrics
(anyone else gets 404, as for a page that does not exist).
"""

from __future__ import annotations

from fastapi import FastAPI, Response
from fastapi.openapi.docs import get_swagger_ui_html
from fastapi.responses import HTMLResponse, JSONResponse

from server.core.metrics import Metrics
from server.core.settings import Settings
from server.deps import CurrentAdmin, CurrentUser


def install_exposed(app: FastAPI, settings: Settings, metrics: Metrics) -> None:
    metrics_access = settings.exposure("metrics_access")
    if metrics_access == "public":

        @app.get("/metrics", include_in_schema=False)
        async def prometheus_metrics() -> Response:
            return metrics.render()

    elif metrics_access == "login":

        @app.get("/metrics", include_in_schema=False)
        async def prometheus_metrics_for_admins(_admin: CurrentAdmin) -> Response:
            return metrics.render()

    if settings.exposure("api_docs") == "login":

        @app.get("/api/openapi.json", include_in_schema=False)
        async def openapi_for_users(_user: CurrentUser) -> JSONResponse:
            return JSONResponse(app.openapi())

        @app.get("/api/docs", include_in_schema=False)
        async def docs_for_users(_user: CurrentUser) -> HTMLResponse:
            return get_swagger_ui_html(openapi_url="/api/openapi.json", title=app.title)
