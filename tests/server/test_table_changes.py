"""What `Database.transaction` records of the tables a unit of work changed, and when."""

from __future__ import annotations

import pytest
from fastapi import FastAPI
from sqlalchemy import delete, event, select, text, update

from server.accounts.models import LoginFailure, School
from server.classes.models import SchoolClass
from server.core.changes import begin_mark
from server.core.database import Database
from server.core.errors import NotFound
from server.core.sqlite_driver import writer_of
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


async def test_a_read_ends_without_a_commit_and_every_write_is_committed(db: Database) -> None:
    """A unit of work that only read closes instead of committing (a read's cheapest end);
    whatever wrote is committed, plain SQL through the session included."""
    commits: list[object] = []

    def on_commit(connection: object) -> None:
        commits.append(connection)

    # on the inline SQLite driver a unit of work that wrote below the ORM commits on the
    # driver's connection (no engine event): its units released into the group commits
    writer = writer_of(db.engine)
    units_before = writer.units if writer is not None else 0

    def committed() -> int:
        return writer.units - units_before if writer is not None else len(commits)

    event.listen(db.engine.sync_engine, "commit", on_commit)
    try:
        async with db.transaction() as session:
            await session.execute(select(School))
        assert committed() == 0
        writes = [
            update(School).where(School.id == 1).values(name="By statement"),
            text("UPDATE schools SET name = 'By plain SQL' WHERE id = 1"),
        ]
        for write in writes:
            async with db.transaction() as session:
                await session.execute(write)
            async with db.transaction() as session:
                name = await session.scalar(select(School.name).where(School.id == 1))
            assert name == ("By statement" if write is writes[0] else "By plain SQL")
        async with db.transaction() as session:
            school = await session.get(School, 1)
            assert school is not None
            school.name = "By flush"
        async with db.transaction() as session:
            assert await session.scalar(select(School.name).where(School.id == 1)) == "By flush"
        assert committed() == 3
    finally:
        event.remove(db.engine.sync_engine, "commit", on_commit)
