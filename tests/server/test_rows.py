"""Rows below SQLAlchemy's execution (`server.core.rows`): the same rows, of the same types, as
SQLAlchemy's own execution gives, for every kind of column and statement the reads use; in
the unit of work's transaction; and SQLAlchemy's way wherever something listens or fails."""

from __future__ import annotations

import datetime as dt
import enum
from collections.abc import AsyncIterator, Callable
from pathlib import Path
from typing import Any

import pytest
from sqlalchemy import (
    JSON,
    Boolean,
    Column,
    Connection,
    DateTime,
    Enum,
    Float,
    ForeignKey,
    Integer,
    MetaData,
    String,
    Table,
    bindparam,
    event,
    func,
    insert,
    literal,
    select,
    text,
)
from sqlalchemy.exc import OperationalError
from sqlalchemy.ext.asyncio import AsyncEngine

from server.core import sqlite_driver
from server.core.database import Database, UTCDateTime, dispose_engine, make_engine
from server.core.rows import execute_rows
from server.core.unit_of_work import read_rows, read_values


class Colour(enum.Enum):
    red = "red"
    green = "green"


METADATA = MetaData()
THINGS = Table(
    "things",
    METADATA,
    Column("id", Integer, primary_key=True),
    Column("name", String(40)),
    Column("at", UTCDateTime),
    Column("naive_at", DateTime),
    Column("doc", JSON),
    Column("colour", Enum(Colour)),
    Column("flag", Boolean),
    Column("weight", Float),
)
PARTS = Table(
    "parts",
    METADATA,
    Column("id", Integer, primary_key=True),
    Column("thing_id", ForeignKey("things.id")),
    Column("label", String(40)),
)
BERLIN = dt.timezone(dt.timedelta(hours=2))
ROWS = [
    {
        "id": 1,
        "name": "full",
        "at": dt.datetime(2026, 7, 1, 14, 30, 5, 123456, tzinfo=BERLIN),
        "naive_at": dt.datetime(2026, 7, 1, 12, 0),
        "doc": {"a": [1, 2.5, None], "b": "ü"},
        "colour": Colour.green,
        "flag": True,
        "weight": 1.25,
    },
    {
        "id": 2,
        "name": None,
        "at": None,
        "naive_at": None,
        "doc": None,
        "colour": None,
        "flag": None,
        "weight": None,
    },
    {
        "id": 3,
        "name": "false",
        "at": dt.datetime(1999, 12, 31, 23, 59, tzinfo=dt.UTC),
        "naive_at": None,
        "doc": [],
        "colour": Colour.red,
        "flag": False,
        "weight": 0.0,
    },
]
_ID = bindparam("thing_id", type_=Integer)
_IDS = bindparam("ids", expanding=True)
STATEMENTS: dict[str, tuple[Any, list[dict[str, Any]]]] = {
    "every column": (select(THINGS).order_by(THINGS.c.id), [{}]),
    "by a bound id": (select(THINGS).where(THINGS.c.id == _ID), [{"thing_id": 1}, {"thing_id": 3}]),
    "a literal of its own": (
        select(THINGS.c.name, literal(7).label("seven")).where(THINGS.c.flag.is_(True)),
        [{}],
    ),
    "a list (expanding)": (
        select(THINGS.c.id, THINGS.c.at).where(THINGS.c.id.in_(_IDS)).order_by(THINGS.c.id),
        [{"ids": [1, 3]}, {"ids": [2]}, {"ids": []}, {"ids": [1, 2, 3]}],
    ),
    "a bound datetime and enum": (
        select(THINGS.c.id).where(
            THINGS.c.at < bindparam("before", type_=UTCDateTime),
            THINGS.c.colour == bindparam("colour", type_=Enum(Colour)),
        ),
        [{"before": dt.datetime(2027, 1, 1, tzinfo=dt.UTC), "colour": Colour.green}],
    ),
    "a join, a count, a page": (
        select(THINGS.c.id, func.count(PARTS.c.id).label("parts"), func.max(PARTS.c.label))
        .outerjoin(PARTS, PARTS.c.thing_id == THINGS.c.id)
        .group_by(THINGS.c.id)
        .order_by(THINGS.c.id)
        .offset(bindparam("offset", type_=Integer))
        .limit(bindparam("limit", type_=Integer)),
        [{"offset": 0, "limit": 2}, {"offset": 1, "limit": 5}, {"offset": 9, "limit": 5}],
    ),
    "text that SQLAlchemy did not write": (
        select(THINGS.c.id, THINGS.c.at).where(THINGS.c.id >= 10).order_by(THINGS.c.id),
        [{}],
    ),
}


@pytest.fixture
async def engine(tmp_path: Path) -> AsyncIterator[AsyncEngine]:
    engine = make_engine(f"sqlite+aiosqlite:///{tmp_path / 'rows.db'}")
    async with engine.begin() as conn:
        await conn.run_sync(METADATA.create_all)
        await conn.execute(insert(THINGS), ROWS)
        await conn.execute(
            insert(PARTS), [{"thing_id": 1, "label": "x"}, {"thing_id": 1, "label": None}]
        )
        # datetimes as other writers leave them: with an offset, a "Z", a date alone
        await conn.execute(
            text("INSERT INTO things (id, at) VALUES (10, :a), (11, :b), (12, :c)"),
            {"a": "2026-07-01 14:30:05+02:00", "b": "2026-07-01 12:30:05.5Z", "c": "2026-07-01"},
        )
    yield engine
    await dispose_engine(engine)


def _typed(rows: list[Any]) -> list[tuple[tuple[str, ...], list[tuple[type, Any]]]]:
    """Rows as what a caller can tell of them: their fields, each value and its type (a
    datetime's offset too)."""
    return [
        (
            row._fields,
            [(type(v), (v, v.utcoffset()) if isinstance(v, dt.datetime) else v) for v in row],
        )
        for row in rows
    ]


@pytest.fixture
def reads_below(monkeypatch: pytest.MonkeyPatch) -> list[str]:
    """The SQL each read below SQLAlchemy's execution ran."""
    ran: list[str] = []
    original = sqlite_driver.Connection.read_now

    def spy(self: Any, operation: str, parameters: Any) -> list[Any]:
        ran.append(operation)
        return original(self, operation, parameters)

    monkeypatch.setattr(sqlite_driver.Connection, "read_now", spy)
    return ran


@pytest.mark.parametrize("name", list(STATEMENTS))
async def test_rows_are_sqlalchemys_own_value_for_value_and_type_for_type(
    engine: AsyncEngine, reads_below: list[str], name: str
) -> None:
    statement, param_sets = STATEMENTS[name]

    def both(connection: Connection) -> list[tuple[Any, Any]]:
        pairs = []
        for params in param_sets * 2:  # (the first execution of each is SQLAlchemy's)
            ours = execute_rows(connection, statement, params)
            pairs.append((_typed(ours), _typed(connection.execute(statement, params).all())))
        return pairs

    async with engine.begin() as conn:
        pairs = await conn.run_sync(both)
    for ours, theirs in pairs:
        assert ours == theirs
    assert len(reads_below) == 2 * len(param_sets) - 1, "the statement never ran below"
    assert any(rows for rows, _ in pairs), "nothing was compared"


@pytest.mark.parametrize("name", list(STATEMENTS))
async def test_plain_rows_are_tuples_of_sqlalchemys_own_values(
    engine: AsyncEngine, reads_below: list[str], name: str
) -> None:
    """`plain`: tuples (no `Row`), each value and its type as SQLAlchemy's row holds it,
    whether read below its execution or its way (the first execution)."""
    statement, param_sets = STATEMENTS[name]

    def both(connection: Connection) -> list[tuple[Any, Any]]:
        pairs = []
        for params in param_sets * 2:
            ours = execute_rows(connection, statement, params, plain=True)
            assert all(type(row) is tuple for row in ours)
            theirs = connection.execute(statement, params).all()
            pairs.append((_values(ours), _values([tuple(row) for row in theirs])))
        return pairs

    async with engine.begin() as conn:
        pairs = await conn.run_sync(both)
    for ours, theirs in pairs:
        assert ours == theirs
    assert len(reads_below) == 2 * len(param_sets) - 1, "the statement never ran below"
    assert any(rows for rows, _ in pairs), "nothing was compared"


def _values(rows: list[tuple[Any, ...]]) -> list[list[tuple[type, Any]]]:
    return [
        [(type(v), (v, v.utcoffset()) if isinstance(v, dt.datetime) else v) for v in row]
        for row in rows
    ]


async def test_read_values_are_read_rows_as_tuples_in_a_unit_of_work(
    tmp_path: Path, reads_below: list[str]
) -> None:
    db = Database(f"sqlite+aiosqlite:///{tmp_path / 'values.db'}")
    statement = select(THINGS).order_by(THINGS.c.id)
    try:
        async with db.engine.begin() as conn:
            await conn.run_sync(METADATA.create_all)
            await conn.execute(insert(THINGS), ROWS)
        for _ in range(2):  # (SQLAlchemy's way first, then below it)
            async with db.transaction() as session:
                values = await read_values(session, statement)
                rows = await read_rows(session, statement)
            assert all(type(row) is tuple for row in values)
            assert _values(values) == _values([tuple(row) for row in rows])
            assert len(values) == len(ROWS)
    finally:
        await db.dispose()
    assert len(reads_below) == 3


async def test_the_columns_convert_as_the_models_say(engine: AsyncEngine) -> None:
    """(what the comparison above compares: not all strings)"""
    statement = select(THINGS).where(THINGS.c.id == _ID)
    async with engine.begin() as conn:
        for _ in range(2):
            (row,) = await conn.run_sync(execute_rows, statement, {"thing_id": 1})
    assert row.at == ROWS[0]["at"] and row.at.tzinfo is dt.UTC
    assert row.naive_at == dt.datetime(2026, 7, 1, 12, 0)
    assert row.doc == {"a": [1, 2.5, None], "b": "ü"}
    assert row.colour is Colour.green and row.flag is True and row.weight == 1.25


async def test_a_read_sees_what_its_unit_of_work_wrote_and_no_other_does(
    tmp_path: Path, reads_below: list[str]
) -> None:
    db = Database(f"sqlite+aiosqlite:///{tmp_path / 'unit.db'}")
    statement = select(THINGS.c.id, THINGS.c.name).order_by(THINGS.c.id)
    try:
        async with db.engine.begin() as conn:
            await conn.run_sync(METADATA.create_all)
        async with db.transaction() as session:
            assert await read_rows(session, statement) == []  # (SQLAlchemy's: the first)
        async with db.transaction() as session, db.transaction() as other:
            await session.execute(insert(THINGS).values(id=5, name="new"))
            assert [tuple(r) for r in await read_rows(session, statement)] == [(5, "new")]
            assert await read_rows(other, statement) == []
        async with db.transaction() as session:
            assert [tuple(r) for r in await read_rows(session, statement)] == [(5, "new")]
    finally:
        await db.dispose()
    assert len(reads_below) == 3


async def test_statement_listeners_see_every_statement(
    engine: AsyncEngine, reads_below: list[str]
) -> None:
    statement = select(THINGS.c.id).where(THINGS.c.id == _ID)
    seen: list[str] = []

    def note(*args: Any) -> None:
        seen.append(args[2])

    async with engine.begin() as conn:
        await conn.run_sync(execute_rows, statement, {"thing_id": 1})
        await conn.run_sync(execute_rows, statement, {"thing_id": 1})
        event.listen(engine.sync_engine, "before_cursor_execute", note)
        rows = await conn.run_sync(execute_rows, statement, {"thing_id": 1})
        event.remove(engine.sync_engine, "before_cursor_execute", note)
        await conn.run_sync(execute_rows, statement, {"thing_id": 1})
    assert [tuple(r) for r in rows] == [(1,)]
    assert len(seen) == 1 and "things" in seen[0]
    assert len(reads_below) == 2  # before the listener and after it was removed


async def test_a_failing_read_fails_as_sqlalchemy_raises_it(engine: AsyncEngine) -> None:
    statement = select(PARTS.c.id)
    async with engine.begin() as conn:
        await conn.run_sync(execute_rows, statement, {})
        await conn.execute(text("DROP TABLE parts"))
        with pytest.raises(OperationalError, match="no such table"):
            await conn.run_sync(execute_rows, statement, {})


async def test_a_missing_parameter_is_refused_as_sqlalchemy_refuses_it(
    engine: AsyncEngine,
) -> None:
    statement = select(THINGS.c.id).where(THINGS.c.id == bindparam("needed", type_=Integer))
    run: Callable[[Connection], Any] = lambda c: execute_rows(c, statement, {})  # noqa: E731
    async with engine.begin() as conn:
        await conn.run_sync(execute_rows, statement, {"needed": 1})
        with pytest.raises(Exception, match="A value is required for bind parameter 'needed'"):
            await conn.run_sync(run)
