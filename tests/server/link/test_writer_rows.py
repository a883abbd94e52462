"""The group writer's SQLite rows (its parameters converted by column, not through the ORM)
read back through the ORM as they were given: times in UTC to the microsecond, whatever
their zone, the enums and flags as the model has them."""

from __future__ import annotations

import datetime as dt
from pathlib import Path

from sqlalchemy import select

from server.core.database import Database
from server.link.models import LinkMessage, MessageStatus
from server.link.topics import Direction, Priority
from server.link.writer import GroupWriter
from tests.server.link.conftest import build_world, fresh_settings


async def test_stored_rows_read_back_as_given(tmp_path: Path, migrated_template: Path) -> None:
    settings = fresh_settings(tmp_path, migrated_template)
    world = await build_world(settings)
    db = Database(settings.resolved_database_url)
    writer = GroupWriter(db.engine)
    sent = dt.datetime(2026, 12, 17, 15, 0, 0, 0, tzinfo=dt.UTC)  # no microseconds
    elsewhere = dt.timezone(dt.timedelta(hours=-7))
    due = dt.datetime(2026, 12, 17, 8, 0, 1, 250_001, tzinfo=elsewhere)
    row = {
        "run_id": world.run_id,
        "direction": Direction.down,
        "seq": 7,
        "op": "publish",
        "topic": "/marsyard/events",
        "priority": Priority.event,
        "client_id": "e1",
        "user_id": None,
        "payload": '{"op": "publish"}',
        "size_bytes": 17,
        "status": MessageStatus.queued,
        "bypass": True,
        "sent_at": sent,
        "departed_at": None,
        "due_at": due,
        "busy_until": due,
        "expires_at": None,
        "delivered_at": None,
        "note": "",
    }
    try:
        writer.start()
        await writer.insert(row)
        async with db.transaction() as session:
            stored = (await session.execute(select(LinkMessage))).scalar_one()
    finally:
        await writer.stop()
        await db.dispose()
    assert stored.direction is Direction.down and stored.priority is Priority.event
    assert stored.status is MessageStatus.queued and stored.bypass is True
    assert stored.sent_at == sent and stored.sent_at.tzinfo is not None
    assert stored.due_at == due and stored.busy_until == due  # the same instant, in UTC
    assert stored.departed_at is None and stored.expires_at is None
