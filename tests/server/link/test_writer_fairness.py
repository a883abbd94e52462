"""A group commit holds at most a share of one line's writes: a flood on one run's line (a
rover's events, a person's ten sockets) does not fill the group another run's command waits
for, and each line's writes still commit in the order they were submitted. A group's rows
are written on the event loop, not on the writer's thread, where each row waited for the GIL
while a flood kept the loop busy."""

from __future__ import annotations

import asyncio
import datetime as dt
import threading
import time
from pathlib import Path

from server.core.database import Database
from server.core.sqlite_driver import writer_of
from server.link.models import MessageStatus
from server.link.scheduler import Item
from server.link.topics import Direction, Priority
from server.link.writer import GroupWriter
from tests.server.link.conftest import build_world, fresh_settings

FLOOD = 500


def _queued_command(run_id: int, seq: int, now: float) -> dict[str, object]:
    """A /cmd_vel on `run_id`'s uplink, due `now`, as the writer's row while queued."""
    return Item(
        run_id=run_id,
        direction=Direction.up,
        seq=seq,
        topic="/cmd_vel",
        op="publish",
        priority=Priority.command,
        channel="rover:1:/cmd_vel",
        payload="{}",
        sent=now,
        due=now,
    ).row(MessageStatus.queued)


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
    # the flood went in shares, group after group: 32 beside the student, then alone
    assert writer.batches >= 1 + (FLOOD - 32) // writer.per_line_alone
    assert writer.per_line_alone < FLOOD


async def test_a_line_alone_goes_in_fewer_larger_groups(
    tmp_path: Path, migrated_template: Path
) -> None:
    settings = fresh_settings(tmp_path, migrated_template)
    db = Database(settings.resolved_database_url)
    writer = GroupWriter(db.engine, max_batch=1000, per_line=32)
    now = dt.datetime.now(dt.UTC)
    try:
        writer.start()
        # a burst of one line with no other waiting: a commit (a fsync) per share of it
        burst = [writer.mark(1, "down", seq, "delivered", now) for seq in range(200)]
        await asyncio.gather(*burst)
    finally:
        await writer.stop()
        await db.dispose()
    assert writer.batches <= -(-200 // writer.per_line_alone) < -(-200 // 32)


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


async def test_a_group_s_rows_are_written_on_the_event_loop(
    tmp_path: Path, migrated_template: Path
) -> None:
    settings = fresh_settings(tmp_path, migrated_template)
    world = await build_world(settings)
    db = Database(settings.resolved_database_url)
    writer = GroupWriter(db.engine)
    groups = writer_of(db.engine)
    assert groups is not None
    threads: dict[str, set[int]] = {"INSERT": set(), "UPDATE": set()}

    def traced(statement: str) -> None:  # called on the thread that runs the statement
        verb = statement.lstrip()[:6]
        if verb in threads and "link_messages" in statement:
            threads[verb].add(threading.get_ident())

    groups.connection.set_trace_callback(traced)
    now = time.time()
    rows = [
        _queued_command(world.run_id, seq, now)
        for seq in range(1, 151)  # more than one statement's worth
    ]
    try:
        writer.start()
        await asyncio.gather(*(writer.insert(row) for row in rows))
        marked = dt.datetime.now(dt.UTC)
        await asyncio.gather(
            *(writer.mark(world.run_id, "up", seq, "delivered", marked) for seq in range(1, 151))
        )
        async with db.engine.connect() as conn:
            stored = await conn.exec_driver_sql(
                "SELECT seq, status FROM link_messages WHERE run_id = ? ORDER BY seq",
                (world.run_id,),
            )
            assert [tuple(r) for r in stored] == [(seq, "delivered") for seq in range(1, 151)]
    finally:
        await writer.stop()
        await db.dispose()
    assert threads == {"INSERT": {threading.get_ident()}, "UPDATE": {threading.get_ident()}}


async def test_a_status_change_rides_in_the_next_write_s_commit(
    tmp_path: Path, migrated_template: Path
) -> None:
    """A delivered command's status change starts no commit (a fsync) of its own: it goes in
    the group of the next command stored, and, with none, within `marks_wait_s`."""
    settings = fresh_settings(tmp_path, migrated_template)
    world = await build_world(settings)
    db = Database(settings.resolved_database_url)
    writer = GroupWriter(db.engine, marks_wait_s=600.0)  # never waited out in this test
    now = time.time()

    def command(seq: int) -> dict[str, object]:
        return _queued_command(world.run_id, seq, now)

    try:
        writer.start()
        await writer.insert(command(1))
        assert writer.batches == 1
        delivered = writer.mark(world.run_id, "up", 1, "delivered", dt.datetime.now(dt.UTC))
        await writer.insert(command(2))  # its group holds the first one's status change
        assert delivered.done() and delivered.exception() is None
        assert writer.batches == 2
        # the last one's waits for the next write, or for the writer's stop
        last = writer.mark(world.run_id, "up", 2, "delivered", dt.datetime.now(dt.UTC))
        await writer.stop()
        assert last.done() and last.exception() is None
        waiting = GroupWriter(db.engine, marks_wait_s=0.05)
        waiting.start()
        alone = waiting.mark(world.run_id, "up", 1, "late", dt.datetime.now(dt.UTC))
        await asyncio.wait_for(alone, 60)  # no other write: it goes once it has waited
        await waiting.stop()
        assert waiting.batches == 1
    finally:
        await writer.stop()
        await db.dispose()
