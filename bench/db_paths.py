"""Benchmark of the database path a read takes, three ways, side by side, in one process.

One unit of work is what an authenticated read of the mission list asks of the database: the
bearer token joined to its user, then one page of missions (its class links and the count
ride in the page's statement); then the commit. The same statements (the repositories' own)
run three ways:

- `aiosqlite`: SQLAlchemy's async engine on aiosqlite, which hands every call (a cursor, an
  execute, a fetch, a close) to the connection's thread and wakes the loop with the result;
- `thread_per_unit`: a synchronous engine (pysqlite), the whole unit of work run in one
  `asyncio.to_thread` hand-off (what FastAPI's `run_in_threadpool` would do for a plain `def`
  handler);
- `inline` (the server's, `server.core.sqlite_driver`): the async engine with reads run on
  the event loop and only what may wait for a lock (a write's first statement, its commit) on
  the connection's thread.

Each runs `--units` units of work with `--concurrency` of them in flight at once (the 50
connections of bench/api.py), and reports units per second and the process's CPU time per
unit (steadier than wall time on a shared machine). A write unit (one row inserted and
committed) is measured too, since `inline` hands those to a thread as well.

Run: `.venv/bin/python bench/db_paths.py [--units 4000] [--concurrency 50] [--json]`.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import sys
import tempfile
import time
from collections.abc import Awaitable, Callable
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
_HERE = Path(__file__).resolve().parent
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != _HERE]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

WAYS = ("aiosqlite", "thread_per_unit", "inline")


def _statements() -> tuple[Any, Any]:
    from server.accounts.models import Role
    from server.accounts.repository import _API_TOKEN_WITH_USER
    from server.missions.repository import _page_of_missions

    return _API_TOKEN_WITH_USER, _page_of_missions(Role.student)


def _params(token_row: Any) -> dict[str, Any]:
    """The page's parameters for the token's user (its columns follow the token's)."""
    from server.accounts.models import User
    from server.accounts.repository import _API_TOKEN_COLUMNS

    names, values = User.__table__.columns.keys(), token_row[len(_API_TOKEN_COLUMNS) :]
    user = dict(zip(names, values, strict=True))
    return {"actor_id": user["id"], "school_id": user["school_id"], "offset": 0, "limit": 50}


async def _async_read(sessionmaker: Any, digest: str) -> int:
    token_query, page_query = _statements()
    async with sessionmaker() as session:
        token_row = (await session.execute(token_query, {"token_hash": digest})).one()
        rows = (await session.execute(page_query, _params(token_row))).all()
        await session.commit()
    return len(rows)


def _sync_read(sessionmaker: Any, digest: str) -> int:
    token_query, page_query = _statements()
    with sessionmaker() as session:
        token_row = session.execute(token_query, {"token_hash": digest}).one()
        rows = session.execute(page_query, _params(token_row)).all()
        session.commit()
    return len(rows)


_WRITE = "INSERT INTO login_failures (username, remote_addr, at) VALUES (:u, :a, :t)"


async def _async_write(sessionmaker: Any, n: int) -> None:
    import datetime as dt

    from sqlalchemy import text

    async with sessionmaker() as session:
        await session.execute(text(_WRITE), {"u": f"bench-{n}", "a": "", "t": dt.datetime.now()})
        await session.commit()


def _sync_write(sessionmaker: Any, n: int) -> None:
    import datetime as dt

    from sqlalchemy import text

    with sessionmaker() as session:
        session.execute(text(_WRITE), {"u": f"bench-{n}", "a": "", "t": dt.datetime.now()})
        session.commit()


async def _run(units: int, concurrency: int, unit: Callable[[int], Awaitable[Any]]) -> dict:
    queue = iter(range(units))

    async def worker() -> None:
        for n in queue:
            await unit(n)

    for n in range(20):  # warm the pool and the statement caches
        await unit(n)
    cpu, wall = time.process_time(), time.perf_counter()
    await asyncio.gather(*(worker() for _ in range(concurrency)))
    cpu, wall = time.process_time() - cpu, time.perf_counter() - wall
    return {"units_per_s": round(units / wall, 1), "cpu_us_per_unit": round(1e6 * cpu / units, 1)}


async def _measure_way(way: str, url: str, digests: list[str], args: argparse.Namespace) -> dict:
    from sqlalchemy import create_engine
    from sqlalchemy.ext.asyncio import async_sessionmaker
    from sqlalchemy.orm import sessionmaker

    from server.core.database import make_engine

    def digest(n: int) -> str:
        return digests[n % len(digests)]

    if way == "thread_per_unit":
        engine = create_engine(url.replace("+aiosqlite", "+pysqlite"), pool_size=20)
        sync_sessions = sessionmaker(engine, expire_on_commit=False)
        read = lambda n: asyncio.to_thread(_sync_read, sync_sessions, digest(n))  # noqa: E731
        write = lambda n: asyncio.to_thread(_sync_write, sync_sessions, n)  # noqa: E731
        dispose: Callable[[], Any] = engine.dispose
    else:
        async_engine = make_engine(url, sqlite_synchronous="NORMAL", sqlite_driver=way)  # type: ignore[arg-type]
        async_sessions = async_sessionmaker(async_engine, expire_on_commit=False)
        read = lambda n: _async_read(async_sessions, digest(n))  # noqa: E731
        write = lambda n: _async_write(async_sessions, n)  # noqa: E731
        dispose = async_engine.dispose
    try:
        figures = {
            "read": await _run(args.units, args.concurrency, read),
            "write": await _run(args.units // 4, args.concurrency, write),
        }
    finally:
        result = dispose()
        if asyncio.iscoroutine(result):
            await result
    return figures


def measure(args: argparse.Namespace) -> dict[str, Any]:
    from bench.api import seed
    from server.core.security import token_digest

    with tempfile.TemporaryDirectory(prefix="marsyard-bench-db-") as tmp:
        data_dir = Path(tmp) / "data"
        world = seed(data_dir, missions=40, writers=0)  # bench/api.py's, one student's token
        url = f"sqlite+aiosqlite:///{(data_dir / 'marsyard.db').as_posix()}"
        digests = [token_digest(world.token)]
        figures: dict[str, Any] = {"units": args.units, "concurrency": args.concurrency}
        for way in WAYS:
            figures[way] = asyncio.run(_measure_way(way, url, digests, args))
    figures["winner_read"] = max(WAYS, key=lambda way: figures[way]["read"]["units_per_s"])
    return figures


def report(figures: dict[str, Any]) -> None:
    print(
        f"one unit of work of the mission list (token + page + commit), "
        f"{figures['concurrency']} in flight, {figures['units']} units; a write: one insert"
    )
    for way in WAYS:
        read, write = figures[way]["read"], figures[way]["write"]
        print(
            f"  {way:16s} read {read['units_per_s']:8.0f}/s  {read['cpu_us_per_unit']:7.0f} us CPU"
            f"   write {write['units_per_s']:7.0f}/s  {write['cpu_us_per_unit']:7.0f} us CPU"
        )
    print(f"  fastest read: {figures['winner_read']} (the server uses inline)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--units", type=int, default=4000)
    parser.add_argument("--concurrency", type=int, default=50)
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args()
    figures = measure(args)
    print(json.dumps(figures)) if args.json else report(figures)


if __name__ == "__main__":
    main()
