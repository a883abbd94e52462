"""`PlainPage`: the lists' pages written by orjson from rows, byte for byte the JSON pydantic
writes of the same page; schemas whose fields orjson could write otherwise are refused when
the page is made, and rows whose columns are not the schema's fields are an error."""

from __future__ import annotations

import datetime as dt
import decimal
import enum
from collections import namedtuple
from typing import Any

import orjson
import pytest
from pydantic import BaseModel, Field, TypeAdapter, field_serializer

from server.core.pagination import Page, PageParams, PageRows, PlainPage


class Colour(enum.StrEnum):
    red = "red"
    blue = "blue"


class Inner(BaseModel):
    period_s: float
    name: str | None = None


class Item(BaseModel):
    id: int
    name: str
    colour: Colour
    ratio: float | None
    on: bool
    at: dt.datetime
    until: dt.datetime | None
    ids: list[int]
    extra: dict[str, Any]
    inner: Inner | None


Columns = namedtuple(  # a row: what the reads hand over, with its `_fields`
    "Columns", ["id", "name", "colour", "ratio", "on", "at", "until", "ids", "extra", "inner"]
)

UTC = dt.UTC
INNER = Inner(period_s=600)  # (a whole number of seconds, written as a float)
ROWS = [
    Columns(
        1,
        'quote " backslash \\ tab \t newline \n nul \x00 bell \x07 del \x7f',
        Colour.red,
        0.1 + 0.2,
        True,
        dt.datetime(2026, 12, 18, 5, 24, 37, 267404, tzinfo=UTC),
        None,
        [1, 2],
        {"seed": 7, "gain": 1e16, "tiny": 1e-7, "deep": [{"a": None}], "neg": -0.0},
        orjson.Fragment(INNER.model_dump_json()),  # as the missions' windows
    ),
    Columns(
        2**31 - 1,
        "élève 火星 🚀 \u2028 \ufeff",
        Colour.blue,
        None,
        False,
        dt.datetime(2026, 1, 1, 0, 0, 0, tzinfo=UTC),  # no microseconds: none written
        dt.datetime(2026, 1, 1, 0, 0, 0, 1, tzinfo=UTC),
        [],
        {},
        None,
    ),
]


def _pydantic_json(model: type[BaseModel], items: list[dict[str, Any]], page: PageParams) -> bytes:
    adapter = TypeAdapter(Page[model])  # type: ignore[valid-type]
    # (the model itself where the row holds its JSON)
    plain = [
        {**item, "inner": INNER} if isinstance(item["inner"], orjson.Fragment) else item
        for item in items
    ]
    listed = {"items": plain, "total": 9, "offset": page.offset, "limit": page.limit}
    return adapter.dump_json(adapter.validate_python(listed))


def test_a_page_is_the_json_pydantic_writes_byte_for_byte() -> None:
    page = PageParams(offset=0, limit=2)
    writer = PlainPage(Item)
    items = writer.items(ROWS)
    body = writer.response(items, 9, page).body
    assert body == _pydantic_json(Item, items, page)
    assert b'"at":"2026-01-01T00:00:00Z"' in body and b'"colour":"blue"' in body


def test_columns_past_the_fields_are_left_out_and_missing_fields_added_by_the_caller() -> None:
    Wider = namedtuple("Wider", [*Columns._fields, "total"])
    items = PlainPage(Item).items([Wider(*ROWS[0], 90)])
    assert list(items[0]) == list(Item.model_fields)
    Narrower = namedtuple("Narrower", Columns._fields[:3])
    assert PlainPage(Item).items([Narrower(*ROWS[0][:3])]) == [
        {"id": 1, "name": ROWS[0].name, "colour": Colour.red}
    ]
    assert PlainPage(Item).items([]) == []


def test_one_page_writer_serves_statements_of_any_width() -> None:
    """Each number of leading columns a statement shares with the fields has its own
    function of rows (`items`): one writer given a wider, a narrower and a wide row again."""
    writer = PlainPage(Item)
    Wider = namedtuple("Wider", [*Columns._fields, "total"])
    Narrower = namedtuple("Narrower", Columns._fields[:2])
    assert writer.items([Wider(*ROWS[0], 90), Wider(*ROWS[1], 90)]) == [
        dict(zip(Item.model_fields, row, strict=True)) for row in ROWS
    ]
    assert writer.items([Narrower(1, "a"), Narrower(2, "b")]) == [
        {"id": 1, "name": "a"},
        {"id": 2, "name": "b"},
    ]
    assert writer.items(ROWS) == [dict(zip(Item.model_fields, row, strict=True)) for row in ROWS]


def test_a_field_name_is_only_ever_a_key_of_the_rows_dicts() -> None:
    from server.core.pagination import _dicts_maker

    odd = ("a'b", 'c"}] or [{"d', "row[0]", "__import__('os')")
    assert _dicts_maker(odd)([(1, 2, 3, 4, 5)]) == [dict(zip(odd, (1, 2, 3, 4), strict=True))]


def test_columns_not_in_the_schemas_order_are_an_error() -> None:
    Swapped = namedtuple("Swapped", ["name", "id"])
    with pytest.raises(ValueError, match="are not the fields"):
        PlainPage(Item).items([Swapped("a", 1)])
    with pytest.raises(ValueError, match="are not the fields"):
        PlainPage(Item).items(PageRows([("a", 1)], ("name", "id")))


def test_a_page_of_plain_tuples_is_the_page_of_its_rows() -> None:
    """`read_page`'s rows: tuples, their columns named once for all of them."""
    writer = PlainPage(Item)
    plain = PageRows([(*row, 90) for row in ROWS], (*Columns._fields, "total"))
    assert writer.items(plain) == writer.items(ROWS)
    page = PageParams(offset=0, limit=2)
    assert writer.response(writer.items(plain), 9, page).body == _pydantic_json(
        Item, writer.items(ROWS), page
    )


class WithDuration(BaseModel):
    id: int
    took: dt.timedelta  # pydantic writes "PT1S"; orjson refuses it


class WithDecimal(BaseModel):
    price: decimal.Decimal | None  # pydantic writes a string


class WithBytes(BaseModel):
    data: bytes


class WithAlias(BaseModel):
    id: int = Field(serialization_alias="identifier")


class WithSerializer(BaseModel):
    at: dt.datetime

    @field_serializer("at")
    def _date_only(self, value: dt.datetime) -> str:
        return value.date().isoformat()


@pytest.mark.parametrize("model", [WithDuration, WithDecimal, WithBytes, WithAlias, WithSerializer])
def test_a_schema_orjson_could_write_otherwise_is_refused(model: type[BaseModel]) -> None:
    with pytest.raises(TypeError, match=model.__name__):
        PlainPage(model)


class Shade(enum.Enum):
    LIGHT = "light"  # stored by name: the text is not the value a page writes


def test_an_enum_column_storing_its_values_is_read_as_that_text() -> None:
    from sqlalchemy import Column, Enum, Integer, MetaData, String, Table

    from server.core.pagination import enum_as_text, page_column

    table = Table(
        "paints",
        MetaData(),
        Column("id", Integer, primary_key=True),
        Column("colour", Enum(Colour, native_enum=False)),
        Column("shade", Enum(Shade, native_enum=False)),
    )
    as_text = enum_as_text(table.c.colour)
    assert as_text.key == "colour" and isinstance(as_text.type, String)
    assert enum_as_text(table.c.shade) is table.c.shade
    assert enum_as_text(table.c.id) is table.c.id
    assert isinstance(page_column(table.c.colour).type, String)
    assert page_column(table.c.id) is table.c.id


# --- datetimes read for a page (`page_datetime`) -----------------------------------------


class Stamped(BaseModel):
    id: int
    at: dt.datetime | None


# what SQLAlchemy writes, and what other writers may have left (an offset, a "T", no
# microseconds, a date alone), and NULL
STORED_STAMPS = [
    "2026-12-18 05:24:37.267404",
    "2026-12-18 05:24:37.228100",  # (trailing zeros: written, all six digits)
    "2026-01-01 00:00:00.000000",  # (no microseconds: none written)
    "2026-01-01 00:00:00.000001",
    "2026-07-01 12:30:05",
    "2026-07-01T12:30",
    "2026-07-01 14:30:05+02:00",
    "2026-07-01 12:30:05.5Z",
    "2026-07-01 07:30:05-05",
    "2026-07-01",
    None,
]


def _stamps_table() -> Any:
    from sqlalchemy import Column, Integer, MetaData, Table

    from server.core.database import UTCDateTime

    return Table(
        "stamps",
        MetaData(),
        Column("id", Integer, primary_key=True),
        Column("at", UTCDateTime),
    )


def test_datetimes_read_for_a_page_are_written_as_pydantic_writes_them() -> None:
    from sqlalchemy import create_engine, insert, select

    from server.core.database import UTCDateTime
    from server.core.pagination import page_datetime

    stamps = _stamps_table()
    engine = create_engine("sqlite://")
    stamps.metadata.create_all(engine)
    written = dt.datetime(2026, 3, 4, 5, 6, 7, 890000, tzinfo=dt.timezone(dt.timedelta(hours=-3)))
    with engine.begin() as connection:
        connection.execute(
            insert(stamps),
            [{"id": i, "at": None} for i in range(len(STORED_STAMPS))]
            + [{"id": 99, "at": written}],
        )
        for i, stored in enumerate(STORED_STAMPS):  # (as text, behind SQLAlchemy's back)
            connection.exec_driver_sql("UPDATE stamps SET at = ? WHERE id = ?", (stored, i))
        for_page = page_datetime(stamps.c.at)
        rows = connection.execute(select(stamps.c.id, for_page).order_by(stamps.c.id)).all()
        as_read = connection.execute(select(stamps.c.id, stamps.c.at).order_by(stamps.c.id)).all()
    assert isinstance(for_page.type, UTCDateTime) and for_page.key == "at"
    assert page_datetime(for_page) is for_page and page_datetime(stamps.c.id) is stamps.c.id
    assert isinstance(rows[0].at, dt.datetime) and rows[0].at.tzinfo is None  # (naive, UTC)
    page = PageParams(offset=0, limit=50)
    writer = PlainPage(Stamped)
    body = writer.response(writer.items(rows), 9, page).body
    adapter = TypeAdapter(Page[Stamped])
    listed = {"items": [dict(row._mapping) for row in as_read], "total": 9, "offset": 0}
    assert body == adapter.dump_json(adapter.validate_python({**listed, "limit": 50}))
    for expected in (
        b'"at":"2026-12-18T05:24:37.228100Z"',
        b'"at":"2026-01-01T00:00:00Z"',
        b'"at":"2026-07-01T12:30:05Z"',  # (the offset's instant, in UTC)
        b'"at":"2026-03-04T08:06:07.890000Z"',
        b'"at":null',
    ):
        assert expected in body


def test_a_stored_text_that_is_no_datetime_is_an_error_for_a_page_too() -> None:
    from sqlalchemy import create_engine, select

    from server.core.pagination import page_datetime

    stamps = _stamps_table()
    engine = create_engine("sqlite://")
    stamps.metadata.create_all(engine)
    with engine.begin() as connection:
        connection.exec_driver_sql("INSERT INTO stamps (id, at) VALUES (1, 'next tuesday')")
        with pytest.raises(ValueError, match="next tuesday"):
            connection.execute(select(page_datetime(stamps.c.at))).all()
