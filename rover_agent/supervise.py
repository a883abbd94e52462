"""Watched background tasks: none dies silently, none looks alive while doing nothing.

`watch(name, body, restart=...)` runs `body()`; when it raises, the traceback is logged and it
is started again after a pause (`restart=True`, for parts the rover can live without for a
while: the link, the camera) or the owner is told to stop in order (`on_fatal`, for the
control loop).
"""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Awaitable, Callable

log = logging.getLogger(__name__)


class Supervisor:
    def __init__(self, on_fatal: Callable[[str], None], restart_after_s: float = 1.0) -> None:
        self.on_fatal = on_fatal
        self.restart_after_s = restart_after_s
        self.tasks: list[asyncio.Task[None]] = []
        self.failures: dict[str, int] = {}

    def watch(self, name: str, body: Callable[[], Awaitable[None]], restart: bool) -> None:
        self.tasks.append(asyncio.create_task(self._run(name, body, restart), name=name))

    async def _run(self, name: str, body: Callable[[], Awaitable[None]], restart: bool) -> None:
        while True:
            try:
                await body()
                return
            except asyncio.CancelledError:
                raise
            except Exception:
                self.failures[name] = self.failures.get(name, 0) + 1
                if not restart:
                    log.exception("task %s failed: stopping the daemon", name)
                    self.on_fatal(f"task {name} failed")
                    return
                log.exception("task %s failed: restarting it", name)
                await asyncio.sleep(self.restart_after_s)

    async def cancel(self) -> None:
        for task in self.tasks:
            task.cancel()
        await asyncio.gather(*self.tasks, return_exceptions=True)
        self.tasks.clear()
