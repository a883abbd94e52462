"""Which process owns a run's delay lines: one at a time, a lease in PostgreSQL.

`LocalLeases` (one process: SQLite, or the in-process bus) owns every run. `PostgresLeases`
takes a session-level advisory lock per run, `pg_try_advisory_lock(LEASE_NAMESPACE, run_id)`,
on one connection of its own. PostgreSQL drops a session's locks when its connection ends,
so a process killed with -9 frees its runs at once (its socket closes with it), and another
process's next claim (every `claim_every_s`) takes them over. A process that loses its lock
connection drops every line it held before anything else can be delivered twice: it gives
up ownership first, then reconnects.

The lock connection is named `marsyard-lease pid=<pid>` (pg_stat_activity.application_name),
so an operator (or a test) can see who owns a run in `pg_locks`.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import os
from collections.abc import Callable, Iterable
from typing import Any, Protocol

from sqlalchemy.engine import make_url

log = logging.getLogger(__name__)

LEASE_NAMESPACE = 0x6D79  # "my": the first key of every lease lock


class Leases(Protocol):
    def owns(self, run_id: int) -> bool: ...

    async def claim(self, run_ids: Iterable[int]) -> list[int]:
        """Try to own these runs; returns those newly owned."""
        ...

    async def release(self, run_id: int) -> None: ...

    async def start(self, lost: Callable[[list[int]], None]) -> None:
        """`lost(run_ids)` is called when ownership is lost without a release."""
        ...

    async def stop(self) -> None: ...

    @property
    def shared(self) -> bool:
        """Whether other processes share the runs (forward to the owner)."""
        ...


class LocalLeases:
    """The embedded default: this process owns every run."""

    shared = False

    def owns(self, run_id: int) -> bool:
        return True

    async def claim(self, run_ids: Iterable[int]) -> list[int]:
        return []

    async def release(self, run_id: int) -> None:
        pass

    async def start(self, lost: Callable[[list[int]], None]) -> None:
        pass

    async def stop(self) -> None:
        pass


class PostgresLeases:
    shared = True

    def __init__(self, database_url: str, *, check_every_s: float = 1.0) -> None:
        url = make_url(database_url).set(drivername="postgresql")
        self._dsn = url.render_as_string(hide_password=False)
        self.check_every_s = check_every_s
        self._owned: set[int] = set()
        self._conn: Any = None
        self._lock = asyncio.Lock()  # one statement at a time on the lock connection
        self._lost: Callable[[list[int]], None] = lambda _ids: None
        self._keeper: asyncio.Task[None] | None = None

    def owns(self, run_id: int) -> bool:
        return run_id in self._owned

    async def _connect(self) -> None:
        import asyncpg

        self._conn = await asyncpg.connect(
            self._dsn, server_settings={"application_name": f"marsyard-lease pid={os.getpid()}"}
        )

    async def start(self, lost: Callable[[list[int]], None]) -> None:
        self._lost = lost
        await self._connect()
        self._keeper = asyncio.create_task(self._keep_forever(), name="link-lease-keeper")
        self._keeper.add_done_callback(_watch)

    async def stop(self) -> None:
        if self._keeper is not None:
            self._keeper.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._keeper
        self._owned.clear()
        if self._conn is not None:
            with contextlib.suppress(Exception):
                await self._conn.close()  # its locks go with it

    async def claim(self, run_ids: Iterable[int]) -> list[int]:
        wanted = sorted({r for r in run_ids if r not in self._owned})
        if not wanted or self._conn is None:
            return []
        async with self._lock:
            rows = await self._conn.fetch(
                "SELECT id FROM unnest($1::int[]) AS id WHERE pg_try_advisory_lock($2, id)",
                wanted,
                LEASE_NAMESPACE,
            )
        got = [int(row["id"]) for row in rows]
        self._owned.update(got)
        return got

    async def release(self, run_id: int) -> None:
        if run_id not in self._owned:
            return
        self._owned.discard(run_id)
        async with self._lock:
            with contextlib.suppress(Exception):
                await self._conn.execute(
                    "SELECT pg_advisory_unlock($1, $2)", LEASE_NAMESPACE, run_id
                )

    async def _keep_forever(self) -> None:
        """The lock connection is alive, or every lease is given up (then reconnect)."""
        while True:
            await asyncio.sleep(self.check_every_s)
            try:
                async with self._lock:
                    await asyncio.wait_for(self._conn.fetchval("SELECT 1"), self.check_every_s)
                continue
            except asyncio.CancelledError:
                raise
            except Exception:
                log.exception("link lease: the lock connection failed; giving up every run")
            lost, self._owned = sorted(self._owned), set()
            with contextlib.suppress(Exception):
                self._conn.terminate()
            self._conn = None
            if lost:
                self._lost(lost)
            while self._conn is None:
                try:
                    await self._connect()
                except Exception:
                    log.exception("link lease: reconnecting failed")
                    await asyncio.sleep(self.check_every_s)


def leases_for(database_url: str, shared_bus: bool) -> Leases:
    """PostgreSQL with a bus across processes: leases; otherwise this process owns all."""
    backend = make_url(database_url).get_backend_name()
    if shared_bus and backend.startswith("postgresql"):
        return PostgresLeases(database_url)
    return LocalLeases()


def _watch(task: asyncio.Task[None]) -> None:
    if not task.cancelled() and task.exception() is not None:
        log.error("link lease keeper died", exc_info=task.exception())
