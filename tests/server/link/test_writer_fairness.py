"""A group commit holds at most a share of one line's writes: a flood on one run's line (a
rover's events, a person's ten sockets) does not fill the group another run's command waits
for, and each line's writes still commit in the order they were submitted."""

from __future__ import annotations

import asyncio
import datetime as dt
from pathlib import Path

from server.core.database import Database
from server.link.writer import GroupWriter
from tests.server.link.conftest import fresh_settings

FLOOD = 500


async def test_another_line_s_write_is_in_the_first_group_behind_a_flood(
    tmp_path: Path, migrated_template: Path
) -> None:
    settings = fresh_settings(tmp_path, migrated_template)
    db = Database(settings.resolved_database_url)
    writer = GroupWriter(db.engine, max_batch=1000, per_line=32)
    committed: list[str] = []
    now = dt.datetime.now(dt.UTC)

    def mark(run_id: int, direction: str, seq: int, name: str) -> asyncio.Future[None]:
        # status changes of rows that are not there: real statements, no foreign keys
        future = writer.mark(run_id, direction, seq, "delivered", now)
        future.add_done_callback(lambda _done: committed.append(name))
        return future

    try:
        writer.start()
        # all queued before the writer's task first runs: the flood is ahead of the student
        flood = [mark(1, "down", seq, f"flood{seq}") for seq in range(FLOOD)]
        student = mark(2, "up", 0, "student")
        await asyncio.gather(*flood, student)
    finally:
        await writer.stop()
        await db.dispose()
    assert committed.index("student") <= 32, "the student's write waited for the flood"
    assert [n for n in committed if n != "student"] == [f"flood{s}" for s in range(FLOOD)]
    assert writer.batches >= FLOOD // 32  # the flood went in shares, group after group


async def test_stop_commits_every_line_s_backlog(tmp_path: Path, migrated_template: Path) -> None:
    settings = fresh_settings(tmp_path, migrated_template)
    db = Database(settings.resolved_database_url)
    writer = GroupWriter(db.engine, max_batch=1000, per_line=4)
    now = dt.datetime.now(dt.UTC)
    try:
        writer.start()
        futures = [
            writer.mark(run, "up", seq, "delivered", now) for run in (1, 2) for seq in range(20)
        ]
        await writer.stop()
        assert all(f.done() and f.exception() is None for f in futures)
    finally:
        await db.dispose()
