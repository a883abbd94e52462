"""What `Database.transaction` records of the tables a unit of work changed, and when."""

from __future__ import annotations

import pytest
from fastapi import FastAPI
from sqlalchemy import delete, select, update

from server.accounts.models import LoginFailure, School
from server.classes.models import SchoolClass
from server.core.changes import begin_mark
from server.core.database import Database
from server.core.errors import NotFound
from server.runtime import runtime_of


@pytest.fixture
def db(app: FastAPI) -> Database:
    database: Database = runtime_of(app).db
    return database


async def test_a_commit_records_what_it_flushed_and_what_the_database_cascades(
    db: Database,
) -> None:
    mark = db.changes.mark()
    async with db.transaction() as session:
        session.add(SchoolClass(school_id=1, name="Cascades"))
    assert db.changes.changed_since({"classes"}, mark)
    # class_members and mission_classes go with a class (ON DELETE CASCADE)
    assert db.changes.changed_since({"class_members"}, mark)
    assert db.changes.changed_since({"mission_classes"}, mark)
    assert not db.changes.changed_since({"rovers", "runs"}, mark)


async def test_statements_record_their_table(db: Database) -> None:
    mark = db.changes.mark()
    async with db.transaction() as session:
        await session.execute(update(School).where(School.id == 1).values(name="Renamed"))
    assert db.changes.changed_since({"schools"}, mark)
    mark = db.changes.mark()
    async with db.transaction() as session:
        await session.execute(delete(LoginFailure))
    assert db.changes.changed_since({"login_failures"}, mark)
    assert not db.changes.changed_since({"schools"}, mark)


async def test_reads_and_rollbacks_record_nothing(db: Database) -> None:
    mark = db.changes.mark()
    async with db.transaction() as session:
        await session.execute(select(School))
    with pytest.raises(NotFound):
        async with db.transaction() as session:
            session.add(SchoolClass(school_id=1, name="Rolled back"))
            await session.flush()
            raise NotFound("gone")
    assert db.changes.mark() == mark


async def test_the_mark_is_taken_when_the_transaction_begins(db: Database) -> None:
    async with db.transaction() as session:
        assert begin_mark(session.sync_session) is None
        await session.execute(select(School))
        began = begin_mark(session.sync_session)
        async with db.transaction() as other:
            other.add(SchoolClass(school_id=1, name="Meanwhile"))
        # the session's mark stays what it was: whatever it read may predate that commit
        assert begin_mark(session.sync_session) == began
        assert db.changes.changed_since({"classes"}, began or 0)
