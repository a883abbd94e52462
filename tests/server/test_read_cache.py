"""The database's read cache (`server.core.read_cache`): what it answers, when it forgets,
and its bounds, on a migrated database whose counters are ticked as the triggers tick them."""

from __future__ import annotations

import shutil
from collections.abc import AsyncIterator
from pathlib import Path

import pytest
from sqlalchemy import text

from server.core.change_counters import CREDENTIALS, MISSIONS, Counters
from server.core.database import Database
from server.core.read_cache import ReadCache, cache_of


@pytest.fixture
async def db(migrated_template: Path, tmp_path: Path) -> AsyncIterator[Database]:
    path = tmp_path / "marsyard.db"
    shutil.copy(migrated_template, path)
    database = Database(f"sqlite+aiosqlite:///{path}")
    yield database
    await database.dispose()


async def _counters(db: Database) -> Counters | None:
    async with db.transaction() as session:
        assert cache_of(session) is db.cache
        return await db.cache.counters(session)


async def _tick(db: Database, name: str) -> None:
    async with db.transaction() as session:
        await session.execute(
            text("UPDATE change_counters SET counter = counter + 1 WHERE name = :name"),
            {"name": name},
        )


async def test_kept_rows_are_answered_until_their_counter_moves(db: Database) -> None:
    cache = db.cache
    counters = await _counters(db)
    cache.keep(MISSIONS, 1, counters, "mission 1")
    cache.keep(CREDENTIALS, "token", counters, "a credential", owner=7)
    counters = await _counters(db)
    assert cache.get(MISSIONS, 1, counters) == "mission 1"
    assert cache.get_all(MISSIONS, [1], counters) == ["mission 1"]
    assert cache.get_all(MISSIONS, [1, 2], counters) is None  # (one not kept)
    await _tick(db, MISSIONS)
    counters = await _counters(db)
    assert cache.get(MISSIONS, 1, counters) is None and cache.size_of(MISSIONS) == 0
    assert cache.get(CREDENTIALS, "token", counters) == "a credential"  # another kind's


async def test_a_unit_that_began_before_the_latest_change_neither_uses_nor_keeps(
    db: Database,
) -> None:
    cache = db.cache
    old = await _counters(db)
    await _tick(db, MISSIONS)
    new = await _counters(db)
    cache.keep(MISSIONS, 1, new, "current")
    assert cache.get(MISSIONS, 1, old) is None
    cache.keep(MISSIONS, 2, old, "read before the change")
    assert cache.get(MISSIONS, 2, new) is None
    assert cache.get(MISSIONS, 1, new) == "current"


async def test_a_unit_that_wrote_reads_no_counters(db: Database) -> None:
    async with db.transaction() as session:
        await session.execute(text("UPDATE change_counters SET counter = counter"))
        assert await db.cache.counters(session) is None


async def test_a_database_made_without_the_migrations_keeps_nothing(
    units_db: Database,
) -> None:
    """`create_all` makes the table but no counters, and no triggers: nothing is kept."""
    async with units_db.transaction() as session:
        assert await units_db.cache.counters(session) is None
    units_db.cache.keep(MISSIONS, 1, None, "unkept")
    assert units_db.cache.size_of(MISSIONS) == 0


async def test_kept_rows_are_bounded_in_all_and_per_owner(db: Database) -> None:
    cache = ReadCache(size=5, per_owner=2)
    async with db.transaction() as session:
        counters = await cache.counters(session)
    for key in range(7):  # the oldest go first
        cache.keep(MISSIONS, key, counters, key)
    assert cache.size_of(MISSIONS) == 5
    assert cache.get_all(MISSIONS, range(2, 7), counters) == [2, 3, 4, 5, 6]
    for key in range(4):  # one owner's third and fourth are read each time instead
        cache.keep(CREDENTIALS, ("token", key), counters, key, owner="student")
    cache.keep(CREDENTIALS, ("token", 9), counters, 9, owner="teacher")
    assert cache.size_of(CREDENTIALS) == 3
    assert cache.get(CREDENTIALS, ("token", 2), counters) is None
    assert cache.get(CREDENTIALS, ("token", 9), counters) == 9
    # a value replaced keeps its owner's count; an eviction gives the owner room again
    cache.keep(CREDENTIALS, ("token", 0), counters, "written", owner="student", replace=True)
    assert cache.get(CREDENTIALS, ("token", 0), counters) == "written"
    small = ReadCache(size=1, per_owner=1)
    async with db.transaction() as session:
        counters = await small.counters(session)
    small.keep(CREDENTIALS, "a", counters, 1, owner="student")
    small.keep(CREDENTIALS, "b", counters, 2, owner="teacher")  # evicts the student's
    small.keep(CREDENTIALS, "c", counters, 3, owner="student")  # evicts the teacher's
    assert small.get(CREDENTIALS, "c", counters) == 3
