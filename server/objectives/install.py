"""Wires the pose recorder into an app: after the link's hub starts, before it stops.

Call `install_objectives(app)` after `install_link`; the recorder is `app.state.pose_recorder`,
its tuning `app.state.recorder_config` (read when the app starts, so a test may set it first).
"""

from __future__ import annotations

import logging
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from typing import Any

from fastapi import FastAPI

from server.objectives.recorder import PoseRecorder, RecorderConfig

log = logging.getLogger(__name__)


def install_objectives(app: FastAPI, config: RecorderConfig | None = None) -> None:
    if getattr(app.state, "recorder_config", None) is not None:
        return  # installed already
    app.state.recorder_config = config or RecorderConfig()
    inner = app.router.lifespan_context

    @asynccontextmanager
    async def lifespan(application: Any) -> AsyncIterator[Any]:
        async with inner(application) as state:
            hub = getattr(application.state, "hub", None)
            if hub is None:
                log.warning("the link is not installed: no poses are recorded")
                yield state
                return
            recorder = PoseRecorder(application.state.db, hub, application.state.recorder_config)
            await recorder.start()
            application.state.pose_recorder = recorder
            try:
                yield state
            finally:
                await recorder.stop()

    app.router.lifespan_context = lifespan
