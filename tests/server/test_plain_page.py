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

from server.core.pagination import Page, PageParams, PlainPage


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


def test_columns_not_in_the_schemas_order_are_an_error() -> None:
    Swapped = namedtuple("Swapped", ["name", "id"])
    with pytest.raises(ValueError, match="are not the fields"):
        PlainPage(Item).items([Swapped("a", 1)])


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

    from server.core.pagination import enum_as_text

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
