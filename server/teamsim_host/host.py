"""The host: one `TeamRun` for every active run of a teamsim mission, and none other.

It follows the runs by looking them up every `poll_s` (a cheap indexed query), so a run
started or ended by any path (the API, a take-over, a teacher's stop, a restart of the server
with runs still active) gets its worker started or ended within about that long.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging

from server.core.database import Database
from server.link.hub import Hub
from server.teamsim_host import repository
from server.teamsim_host.attach import VirtualRover
from server.teamsim_host.config import HostConfig
from server.teamsim_host.session import TeamRun

log = logging.getLogger(__name__)


class TeamsimHost:
    def __init__(self, db: Database, hub: Hub, config: HostConfig | None = None) -> None:
        self.db = db
        self.hub = hub
        self.config = config or HostConfig()
        self.runs: dict[int, TeamRun] = {}
        self._task: asyncio.Task[None] | None = None
        self._stopping = asyncio.Event()

    async def start(self) -> None:
        self._stopping = asyncio.Event()
        await self.reconcile()
        self._task = asyncio.create_task(self._follow(), name="teamsim-host")

    async def stop(self) -> None:
        if self._task is not None:
            # let a look-up in progress finish: a query cancelled midway would answer its
            # database thread after the loop is gone
            self._stopping.set()
            try:
                await asyncio.wait_for(asyncio.shield(self._task), 10.0)
            except TimeoutError:
                self._task.cancel()
                with contextlib.suppress(asyncio.CancelledError):
                    await self._task
        runs, self.runs = list(self.runs.values()), {}
        await asyncio.gather(*(run.stop() for run in runs), return_exceptions=True)

    async def _follow(self) -> None:
        while True:
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(self._stopping.wait(), self.config.poll_s)
            if self._stopping.is_set():
                return
            try:
                await self.reconcile()
            except Exception:  # the database is busy or gone: try again on the next tick
                log.exception("looking up the active teamsim runs failed")

    async def reconcile(self) -> None:
        """Start a worker for each new active teamsim run; stop those of runs that ended."""
        async with self.db.transaction() as session:
            active = await repository.active_teamsim_runs(session)
        ended = [self.runs.pop(run_id) for run_id in list(self.runs) if run_id not in active]
        for run_id, params in active.items():
            if run_id not in self.runs:
                run = TeamRun(run_id, params, VirtualRover(self.hub, run_id), self.config)
                self.runs[run_id] = run
                run.start()
        if ended:
            await asyncio.gather(*(run.stop() for run in ended), return_exceptions=True)
