"""Wires the picture recorder into an app: after the link's hub starts, before it stops.

Call `install_pictures(app)` after `install_link`. The store is `app.state.picture_store`
(under the data directory, `pictures/`), its bounds `app.state.picture_limits` (read when the
app starts, so a test may set them first).
"""

from __future__ import annotations

import logging
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from typing import Any

from fastapi import FastAPI

from server.runs.picture_recorder import PictureRecorder
from server.runs.pictures import PictureLimits, PictureStore

log = logging.getLogger(__name__)


def install_pictures(app: FastAPI, limits: PictureLimits | None = None) -> None:
    if getattr(app.state, "picture_limits", None) is not None:
        return  # installed already
    app.state.picture_limits = limits or PictureLimits()
    inner = app.router.lifespan_context

    @asynccontextmanager
    async def lifespan(application: Any) -> AsyncIterator[Any]:
        async with inner(application) as state:
            store = PictureStore(
                application.state.settings.data_dir / "pictures", application.state.picture_limits
            )
            application.state.picture_store = store
            hub = getattr(application.state, "hub", None)
            if hub is None:
                log.warning("the link is not installed: no pictures are kept")
                yield state
                return
            recorder = PictureRecorder(application.state.db, hub, store)
            await recorder.start()
            application.state.picture_recorder = recorder
            try:
                yield state
            finally:
                await recorder.stop()

    app.router.lifespan_context = lifespan
