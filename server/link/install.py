"""Wires the link into an app: its routes (ahead of any catch-all mount) and the hub's life.

`install_link(app)` adds the websockets and REST routes and wraps the app's lifespan so that
the hub (scheduler, group writer) starts after the database and stops before it.
"""

from __future__ import annotations

from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from typing import Any

from fastapi import FastAPI

from server.core.errors import ERROR_RESPONSES
from server.link.hub import Hub
from server.link.router import router


def install_link(app: FastAPI) -> None:
    before = len(app.router.routes)
    app.include_router(router, responses=ERROR_RESPONSES)
    added = app.router.routes[before:]
    del app.router.routes[before:]
    app.router.routes[0:0] = added  # ahead of the static files mounted at "/"

    inner = app.router.lifespan_context

    @asynccontextmanager
    async def lifespan(application: Any) -> AsyncIterator[Any]:
        async with inner(application) as state:
            hub = Hub(application.state.db, application.state.settings)
            await hub.start()
            application.state.hub = hub
            # a logout or role change here reaches the sockets and caches of every process
            disconnect = application.state.revocations.connect(hub.bus)
            try:
                yield state
            finally:
                disconnect()
                await hub.stop()

    app.router.lifespan_context = lifespan
