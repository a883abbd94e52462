"""The group writer's status changes go in statements of many rows each (`ROWS_A_STATEMENT`),
not one statement a change, and leave the rows as changing them one at a time, in order,
would: a later change of a row wins, a change of a row not stored changes nothing, and each
line's writes complete in the order they were submitted. A run that ends with its uplink
full expires each message, and reports each to its sender, as before."""

from __future__ import annotations

import asyncio
import datetime as dt
import math
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from sqlalchemy import event, select

from server.core.database import Database
from server.link.delayline import LineSpec
from server.link.models import LinkMessage, MessageStatus
from server.link.repository import RUN_ENDED_NOTE
from server.link.scheduler import Item, Scheduler
from server.link.topics import Direction, Priority
from server.link.writer import ROWS_A_STATEMENT, GroupWriter
from tests.server.link.conftest import build_world, fresh_settings

T0 = dt.datetime(2026, 12, 18, 11, 0, 0, 250_001, tzinfo=dt.UTC)
RowState = tuple[str, dt.datetime | None, str]  # (status, delivered_at, note)


def _item(run_id: int, direction: Direction, seq: int, topic: str, now: float) -> Item:
    return Item(
        run_id=run_id,
        direction=direction,
        seq=seq,
        topic=topic,
        op="publish",
        priority=Priority.command if direction is Direction.up else Priority.event,
        channel="rover:1:script",
        payload="{}",
        sent=now,
        due=now + 3600.0,  # (never released while the test runs)
    )


@contextmanager
def _updates(db: Database) -> Iterator[list[str]]:
    """The UPDATE statements `db` runs meanwhile."""
    seen: list[str] = []

    def record(_conn: Any, _cursor: Any, statement: str, *_args: Any) -> None:
        if statement.startswith("UPDATE link_messages"):
            seen.append(statement)

    event.listen(db.engine.sync_engine, "before_cursor_execute", record)
    try:
        yield seen
    finally:
        event.remove(db.engine.sync_engine, "before_cursor_execute", record)


async def _stored(db: Database, run_id: int) -> dict[tuple[str, int], RowState]:
    async with db.transaction() as session:
        query = select(LinkMessage).where(LinkMessage.run_id == run_id)
        rows = (await session.execute(query)).scalars()
        return {
            (row.direction.value, row.seq): (row.status.value, row.delivered_at, row.note)
            for row in rows
        }


async def test_a_groups_changes_leave_the_rows_as_changes_in_turn_would(
    tmp_path: Path, migrated_template: Path
) -> None:
    settings = fresh_settings(tmp_path, migrated_template)
    world = await build_world(settings)
    run_id = world.run_id
    db = Database(settings.resolved_database_url)
    # one group for all the changes: the statements of one commit are counted
    writer = GroupWriter(db.engine, max_batch=1000, per_line=1000)
    now = time.time()
    stored = [_item(run_id, Direction.up, seq, "/marsyard/script", now) for seq in range(1, 301)]
    stored += [_item(run_id, Direction.down, seq, "/marsyard/events", now) for seq in range(1, 41)]
    # (direction, seq, status, delivered_at, note, may_wait), in the order they are made
    changes: list[tuple[str, int, str, dt.datetime, str, bool]] = [
        ("up", seq, "expired", T0, RUN_ENDED_NOTE, False) for seq in range(1, 251)
    ]
    changes += [
        ("down", seq, "delivered", T0 + dt.timedelta(microseconds=seq), "", True)
        for seq in range(1, 41)
    ]
    changes += [
        ("up", 7, "late", T0 + dt.timedelta(seconds=1), "again", False),  # (the later wins)
        ("down", 3, "expired", T0 + dt.timedelta(seconds=2), "gone", True),
        ("up", 999, "delivered", T0, "", False),  # (no such row: nothing changes)
    ]
    try:
        writer.start()
        await asyncio.gather(*(writer.insert(item.row(MessageStatus.queued)) for item in stored))
        expected = {(item.direction.value, item.seq): ("queued", None, "") for item in stored}
        for direction, seq, status, at, note, _ in changes:
            if (direction, seq) in expected:
                expected[(direction, seq)] = (status, at, note)
        batches = writer.batches
        completed: list[int] = []
        with _updates(db) as updates:
            futures = []
            for n, (direction, seq, status, at, note, may_wait) in enumerate(changes):
                future = writer.mark(run_id, direction, seq, status, at, note, may_wait)
                future.add_done_callback(lambda _done, n=n: completed.append(n))
                futures.append(future)
            await asyncio.gather(*futures)
        assert writer.batches == batches + 1
        assert await _stored(db, run_id) == expected
    finally:
        await writer.stop()
        await db.dispose()
    # each line's in the order they were made, the lines in turn (the up line's first)
    assert completed == [n for n, c in enumerate(changes) if c[0] == "up"] + [
        n for n, c in enumerate(changes) if c[0] == "down"
    ]
    rows_changed = len({(direction, seq) for direction, seq, *_ in changes})
    assert len(updates) == math.ceil(rows_changed / ROWS_A_STATEMENT)  # (not one a change)


async def test_a_run_ended_with_its_uplink_full_expires_each_in_few_statements(
    tmp_path: Path, migrated_template: Path
) -> None:
    settings = fresh_settings(tmp_path, migrated_template)
    world = await build_world(settings)
    run_id = world.run_id
    db = Database(settings.resolved_database_url)
    writer = GroupWriter(db.engine, marks_wait_s=0.2)  # (the hub's defaults)
    reported: list[tuple[int, MessageStatus]] = []
    scheduler = Scheduler(
        writer,
        deliver=lambda _item: False,
        notify=lambda item, status: reported.append((item.seq, status)),
    )
    now = time.time()
    # scripts: each change a commit of its own asked at once (they would run twice if sent
    # again); the writer still takes them in groups
    queued = [_item(run_id, Direction.up, seq, "/marsyard/script", now) for seq in range(1, 501)]
    try:
        writer.start()
        await asyncio.gather(*(writer.insert(item.row(MessageStatus.queued)) for item in queued))
        scheduler.add_line(run_id, Direction.up, LineSpec(delay_s=3600.0), now, 501, queued)
        batches = writer.batches
        with _updates(db) as updates:
            assert scheduler.expire_line(run_id, Direction.up, RUN_ENDED_NOTE) == 500
            await writer.stop()  # (what is queued is committed first)
        groups = writer.batches - batches
        rows = await _stored(db, run_id)
    finally:
        scheduler.stop()
        await writer.stop()
        await db.dispose()
    assert reported == [(seq, MessageStatus.expired) for seq in range(1, 501)]
    assert {state[0] for state in rows.values()} == {"expired"}
    assert {state[2] for state in rows.values()} == {RUN_ENDED_NOTE}
    assert len({state[1] for state in rows.values()}) == 1  # (all at the end's one time)
    assert len(rows) == 500
    # a statement for each ROWS_A_STATEMENT changes of a group, not one a change
    assert len(updates) <= math.ceil(500 / ROWS_A_STATEMENT) + groups < 500 / 20
