"""`UTCDateTime` reads every datetime SQLite holds as an aware UTC datetime: what SQLAlchemy
wrote (naive text, read in one parse) and any other text a row may hold (written behind the
server's back, with an offset of its own, or a date alone)."""

from __future__ import annotations

import datetime as dt
from collections.abc import Iterator

import pytest
from sqlalchemy import Column, Engine, Integer, MetaData, Table, create_engine, insert, select, text

from server.core.database import UTCDateTime

METADATA = MetaData()
STAMPS = Table(
    "stamps", METADATA, Column("id", Integer, primary_key=True), Column("at", UTCDateTime)
)


@pytest.fixture
def engine() -> Iterator[Engine]:
    engine = create_engine("sqlite://")
    METADATA.create_all(engine)
    yield engine
    engine.dispose()


def test_a_written_datetime_reads_back_as_the_same_instant_in_utc(engine: Engine) -> None:
    summer = dt.datetime(2026, 7, 1, 14, 30, 5, 123456, tzinfo=dt.timezone(dt.timedelta(hours=2)))
    with engine.begin() as connection:
        connection.execute(insert(STAMPS), [{"id": 1, "at": summer}, {"id": 2, "at": None}])
        stored = connection.execute(text("SELECT at FROM stamps WHERE id = 1")).scalar()
        read = dict(connection.execute(select(STAMPS.c.id, STAMPS.c.at)).all())
    assert stored == "2026-07-01 12:30:05.123456"  # naive, in UTC
    assert read[1] == summer and read[1].tzinfo is dt.UTC
    assert read[2] is None


def test_a_naive_datetime_is_refused() -> None:
    with pytest.raises(ValueError, match="naive datetime"):
        UTCDateTime().process_bind_param(dt.datetime(2026, 7, 1), None)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("stored", "instant"),
    [
        ("2026-07-01 12:30:05.123456", dt.datetime(2026, 7, 1, 12, 30, 5, 123456)),
        ("2026-07-01 12:30:05", dt.datetime(2026, 7, 1, 12, 30, 5)),
        ("2026-07-01T12:30", dt.datetime(2026, 7, 1, 12, 30)),
        ("2026-07-01 14:30:05+02:00", dt.datetime(2026, 7, 1, 12, 30, 5)),
        ("2026-07-01 12:30:05.5Z", dt.datetime(2026, 7, 1, 12, 30, 5, 500000)),
        ("2026-07-01 07:30:05-05", dt.datetime(2026, 7, 1, 12, 30, 5)),
        ("2026-07-01", dt.datetime(2026, 7, 1)),  # (with "+00:00" it would parse naive)
    ],
)
def test_any_stored_text_reads_as_its_instant_in_utc(
    engine: Engine, stored: str, instant: dt.datetime
) -> None:
    with engine.begin() as connection:
        connection.execute(text("INSERT INTO stamps (id, at) VALUES (1, :at)"), {"at": stored})
        read = connection.execute(select(STAMPS.c.at)).scalar()
    assert read == instant.replace(tzinfo=dt.UTC)
    assert read.tzinfo is dt.UTC


def test_a_stored_text_that_is_no_datetime_is_an_error_naming_it(engine: Engine) -> None:
    with engine.begin() as connection:
        connection.execute(text("INSERT INTO stamps (id, at) VALUES (1, 'next tuesday')"))
        with pytest.raises(ValueError, match="next tuesday"):
            connection.execute(select(STAMPS.c.at)).scalar()
