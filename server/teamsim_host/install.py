"""Wires the teamsim host into an app: after the link's hub starts, before it stops.

`install_teamsim_host(app)` wraps the app's lifespan (call it after `install_link`); the host
is `app.state.teamsim_host`, its tuning `app.state.teamsim_config` (read when the app starts,
so a test may set it first). Without a hub (an app without the link) it logs and does nothing.
"""

from __future__ import annotations

import logging
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from typing import Any

from fastapi import FastAPI

from server.teamsim_host.config import HostConfig
from server.teamsim_host.host import TeamsimHost

log = logging.getLogger(__name__)


def install_teamsim_host(app: FastAPI, config: HostConfig | None = None) -> None:
    if getattr(app.state, "teamsim_config", None) is not None:
        return  # installed already: one host per app
    app.state.teamsim_config = config or HostConfig()
    inner = app.router.lifespan_context

    @asynccontextmanager
    async def lifespan(application: Any) -> AsyncIterator[Any]:
        async with inner(application) as state:
            hub = getattr(application.state, "hub", None)
            if hub is None:
                log.warning("the link is not installed: teamsim runs are not simulated")
                yield state
                return
            host = TeamsimHost(application.state.db, hub, application.state.teamsim_config)
            await host.start()
            application.state.teamsim_host = host
            try:
                yield state
            finally:
                await host.stop()

    app.router.lifespan_context = lifespan
