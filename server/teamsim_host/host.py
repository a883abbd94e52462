"""The host: one `TeamRun` for every active run of a teamsim mission, and none other.

It looks the active runs up (a cheap indexed query) when it starts, whenever a run or a
mission changes (a change event on the hub's bus: a run started, ended, taken over or stopped
through the server), and, as the fallback for a change made behind the server's back (the
command line, plain SQL), when none came for `fallback_s`.

With many processes, a run's simulation runs on the process that owns the run's lines (its
virtual rover writes straight onto them): the host looks again whenever this process takes a
run over or gives one up, so a simulation moves with its lines when their owner dies.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
from collections.abc import Callable

from server.core.change_events import ChangeWaiter
from server.core.database import Database
from server.link.hub import Hub
from server.teamsim_host import repository
from server.teamsim_host.attach import VirtualRover
from server.teamsim_host.config import HostConfig
from server.teamsim_host.session import TeamRun

log = logging.getLogger(__name__)


class TeamsimHost:
    def __init__(
        self,
        db: Database,
        hub: Hub,
        config: HostConfig | None = None,
        *,
        fallback_s: float = 15.0,
    ) -> None:
        self.db = db
        self.hub = hub
        self.config = config or HostConfig()
        self.fallback_s = fallback_s
        self.runs: dict[int, TeamRun] = {}
        self._task: asyncio.Task[None] | None = None
        self._changes: ChangeWaiter | None = None
        self._stopping = False
        self._unfollow_ownership: Callable[[], None] | None = None

    async def start(self) -> None:
        self._stopping = False
        # subscribed before the first look-up: a run started meanwhile is not missed
        self._changes = ChangeWaiter(self.hub.bus, ("runs", "missions"))
        self._unfollow_ownership = self.hub.on_ownership_change(self._changes.wake)
        await self.reconcile()
        self._task = asyncio.create_task(self._follow(self._changes), name="teamsim-host")

    async def stop(self) -> None:
        if self._unfollow_ownership is not None:
            self._unfollow_ownership()
            self._unfollow_ownership = None
        if self._changes is not None:
            self._changes.close()
        if self._task is not None and self._changes is not None:
            # let a look-up in progress finish: a query cancelled midway would answer its
            # database thread after the loop is gone
            self._stopping = True
            self._changes.wake()
            try:
                await asyncio.wait_for(asyncio.shield(self._task), 10.0)
            except TimeoutError:
                self._task.cancel()
                with contextlib.suppress(asyncio.CancelledError):
                    await self._task
        runs, self.runs = list(self.runs.values()), {}
        await asyncio.gather(*(run.stop() for run in runs), return_exceptions=True)

    async def _follow(self, changes: ChangeWaiter) -> None:
        while True:
            await changes.wait(self.fallback_s)
            if self._stopping:
                return
            if self._none_of_ours(changes.take()):
                continue
            try:
                await self.reconcile()
            except Exception:  # the database is busy or gone: try again on the next tick
                log.exception("looking up the active teamsim runs failed")

    def _none_of_ours(self, changed: dict[str, set[int] | None]) -> bool:
        """Whether `changed` cannot touch a team simulation: only runs changed, none of them
        one of ours, each started by this process on a mission of another kind (the hub
        knows: `Hub.plain_run`). Anything else (a mission, a run started elsewhere, unknown
        rows, a wake without a change) is looked up: one look-up finds every active run."""
        runs = changed.get("runs")
        if not runs or set(changed) != {"runs"}:
            return False
        return all(run_id not in self.runs and self.hub.plain_run(run_id) for run_id in runs)

    async def reconcile(self) -> None:
        """Start a worker for each new active teamsim run whose lines this process owns; stop
        those of runs that ended or moved to another process."""
        async with self.db.transaction() as session:
            active = await repository.active_teamsim_runs(session)
        active = {run_id: params for run_id, params in active.items() if self.hub.owns(run_id)}
        ended = [self.runs.pop(run_id) for run_id in list(self.runs) if run_id not in active]
        for run_id, params in active.items():
            if run_id not in self.runs:
                run = TeamRun(run_id, params, VirtualRover(self.hub, run_id), self.config)
                self.runs[run_id] = run
                run.start()
        if ended:
            await asyncio.gather(*(run.stop() for run in ended), return_exceptions=True)
