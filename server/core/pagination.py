"""Paginated lists: `?offset=&limit=` in, `{"items", "total", "offset", "limit"}` out."""

from __future__ import annotations

import datetime as dt
import enum
import types
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import lru_cache
from typing import Annotated, Any, Generic, TypeVar, Union, get_args, get_origin

import orjson
from fastapi import Depends, Query, Response
from pydantic import BaseModel
from sqlalchemy import Enum, Integer, Row, Select, String, bindparam, func, select, type_coerce
from sqlalchemy.ext.asyncio import AsyncSession

from server.core.database import PageDateTime, UTCDateTime
from server.core.unit_of_work import read_values

T = TypeVar("T")


@dataclass(frozen=True, slots=True)
class PageParams:
    """`?offset=&limit=`, checked by their `Query` bounds (a dataclass: nothing to validate
    twice)."""

    offset: int = 0
    limit: int = 50


MAX_OFFSET = 1_000_000
MAX_LIMIT = 500
DEFAULT_LIMIT = 50
Offset = Annotated[int, Query(ge=0, le=MAX_OFFSET)]
Limit = Annotated[int, Query(ge=1, le=MAX_LIMIT)]


async def page_params(offset: Offset = 0, limit: Limit = DEFAULT_LIMIT) -> PageParams:
    return PageParams(offset=offset, limit=limit)


PageDep = Annotated[PageParams, Depends(page_params)]


class Page(BaseModel, Generic[T]):
    items: list[T]
    total: int
    offset: int
    limit: int


def implied_total(offset: int, limit: int, count: int) -> int | None:
    """The list's length as a page of `count` rows at `offset` shows it, if it does: a page
    that is not full is the list's last (None: full, or past the end; count then)."""
    if count < limit and (count > 0 or offset == 0):
        return offset + count
    return None


async def fetch_page(
    session: AsyncSession,
    query: Select[*tuple[Any, ...]],
    *,
    offset: int,
    limit: int,
    scalars: bool = True,
) -> tuple[list[Any], int]:
    """A page of `query` (ordered) and the length of the whole list: one statement for a
    page that is not full (most are), a second, a count, only for a full page or one past
    the end. Rows as `scalars` (ORM objects) or as tuples."""
    paged = query.offset(offset).limit(limit)
    if scalars:
        rows: list[Any] = list(await session.scalars(paged))
    else:
        rows = [tuple(row) for row in await session.execute(paged)]
    total = implied_total(offset, limit, len(rows))
    if total is None:
        counted = select(func.count()).select_from(query.order_by(None).subquery())
        total = int(await session.scalar(counted) or 0)
    return rows, total


# the bind parameters of a page's statement built once (`paged`): bound at each call
OFFSET = bindparam("offset", type_=Integer)
LIMIT = bindparam("limit", type_=Integer)


def paged(query: Select[*tuple[Any, ...]]) -> Select[*tuple[Any, ...]]:
    """`query` (ordered) cut to the page `read_page` binds: for statements built once."""
    return query.offset(OFFSET).limit(LIMIT)


def count_of(query: Select[*tuple[Any, ...]]) -> Select[int]:
    """How many rows `query` has (its order dropped): `read_page`'s count, built once too."""
    return select(func.count()).select_from(query.order_by(None).subquery())


class PageRows(list[tuple[Any, ...]]):
    """A page's rows as plain tuples (`read_values`), with the names of their columns: what
    `PlainPage.items` checks against its schema's fields (a `Row`'s `_fields` are made
    anew each time they are asked for)."""

    __slots__ = ("columns",)

    def __init__(self, rows: list[tuple[Any, ...]], columns: tuple[str, ...]) -> None:
        super().__init__(rows)
        self.columns = columns


@lru_cache(maxsize=256)  # (statements built once: a few dozen)
def _columns_of(statement: Select[*tuple[Any, ...]]) -> tuple[str, ...]:
    return tuple(statement.selected_columns.keys())


async def read_page_rows(
    session: AsyncSession, statement: Select[*tuple[Any, ...]], params: dict[str, Any]
) -> PageRows:
    """The rows of `statement` (built once) with `params`, read below the ORM as plain
    tuples (`read_values`), with the statement's column names: what `PlainPage.items` takes."""
    return PageRows(await read_values(session, statement, params), _columns_of(statement))


async def read_page(
    session: AsyncSession,
    page: Select[*tuple[Any, ...]],
    count: Select[int],
    params: dict[str, Any],
    *,
    offset: int,
    limit: int,
) -> tuple[PageRows, int]:
    """A page of plain rows (tuples, `PageRows`; no ORM objects) of the statement `page`
    (built once with `paged`, the rest of its parameters in `params`) and the list's length,
    `count` run only for a full page (as `fetch_page`). Each statement read below the ORM
    (`read_values`): a statement built once skips building and hashing it, and rows skip
    the ORM's objects, which cost more than the query on a short list, and SQLAlchemy's
    `Row`s (a third of a row's conversion, and dearer to read by position than a tuple)."""
    rows = await read_page_rows(session, page, {**params, "offset": offset, "limit": limit})
    total = implied_total(offset, limit, len(rows))
    if total is None:
        total = int((await read_values(session, count, params))[0][0] or 0)
    return rows, total


def enum_as_text(column: Any) -> Any:
    """`column` (a column or a model's attribute) read as its stored text if it is an enum
    column that stores its members' values (ours do: their names are their values): a page
    writes a member as its value, so the text is what it writes, and no member is looked up
    for each row's value (half a microsecond each). Any other column as it is."""
    kind = column.type
    if (
        isinstance(kind, Enum)
        and kind.enum_class is not None
        and list(kind.enums) == [member.value for member in kind.enum_class]
    ):
        return type_coerce(column, String).label(column.key)
    return column


def page_datetime(column: Any) -> Any:
    """`column` (a column or a model's attribute) read as a page writes it if it is a
    `UTCDateTime` column: as `PageDateTime` (on SQLite, naive datetimes in UTC, which
    `PlainPage` writes as UTC, for half the cost of each), under its own name. Any other
    column as it is. For the columns of a page alone: a naive datetime is UTC only there."""
    if isinstance(column.type, UTCDateTime) and not isinstance(column.type, PageDateTime):
        return type_coerce(column, PageDateTime()).label(column.key)
    return column


def page_column(column: Any) -> Any:
    """`column` as a page writes it: an enum as its text (`enum_as_text`), a datetime as
    `page_datetime` reads it, any other as it is."""
    return page_datetime(enum_as_text(column))


# --- pages written by orjson -------------------------------------------------------------

# the values orjson writes as pydantic writes them (with OPT_UTC_Z: `...Z`, no microseconds
# when there are none, shortest round-trip floats, the same string escapes), datetimes UTC:
# aware, or naive as `page_datetime` reads them (OPT_NAIVE_UTC: written as in UTC)
_PLAIN_TYPES = (int, float, str, bool, type(None), dt.datetime)
_PAGE_JSON = orjson.OPT_UTC_Z | orjson.OPT_NAIVE_UTC


def _is_plain(annotation: Any) -> bool:
    """Whether a field of this type, given its value as a read holds it, is written by orjson
    byte for byte as pydantic writes it: plain JSON values, enums (their values), UTC
    datetimes, and lists, dicts and models, which a read gives as plain JSON or as an
    `orjson.Fragment` of the JSON the schema itself writes (a model instance orjson
    refuses: an error, never a different answer)."""
    origin = get_origin(annotation)
    if origin is Annotated:
        return _is_plain(get_args(annotation)[0])
    if origin in (Union, types.UnionType):
        return all(_is_plain(arg) for arg in get_args(annotation))
    if origin in (list, tuple, dict) or annotation is Any:
        return True
    if isinstance(annotation, type):
        if issubclass(annotation, enum.Enum):
            return all(isinstance(member.value, str | int) for member in annotation)
        return annotation in _PLAIN_TYPES or issubclass(annotation, BaseModel)
    return False


def _dicts_maker(fields: tuple[str, ...]) -> Callable[[Sequence[Any]], list[dict[str, Any]]]:
    """A function of rows to a list of one dict a row, of `fields` from the row's leading
    values by position: a comprehension of one dict display written out for these fields,
    as `collections.namedtuple` writes its methods out (half the cost of `dict(zip(fields,
    row))` a row, the row's values read by index, no pairs made). The names go in as
    string literals (`repr`), so any field name is only ever a key."""
    entries = ", ".join(f"{name!r}: row[{index}]" for index, name in enumerate(fields))
    source = f"lambda rows: [{{{entries}}} for row in rows]"
    return eval(source, {"__builtins__": {}})


class PlainPage:
    """Pages of `model`'s items (`Page[model]`'s JSON) written by orjson from rows of plain
    values: for the lists, whose rows come from typed columns and so already hold each
    field's type, no validation pass and no pydantic serializer, a fifth of the cost on a
    page of rows (tests/server/domains/test_read_answers.py holds each list to its schema's
    JSON). Made once per schema; a field of a type orjson might write otherwise (`_is_plain`)
    is refused here, at import."""

    __slots__ = ("_dicts_of", "fields")

    def __init__(self, model: type[BaseModel]) -> None:
        odd = [name for name, f in model.model_fields.items() if not _is_plain(f.annotation)]
        if odd:
            raise TypeError(f"{model.__name__}: orjson may not write {odd} as pydantic does")
        if any(f.alias or f.serialization_alias for f in model.model_fields.values()):
            raise TypeError(f"{model.__name__}: a field written under another name")
        decorators = model.__pydantic_decorators__
        if decorators.field_serializers or decorators.model_serializers:
            raise TypeError(f"{model.__name__}: written by a serializer of its own")
        self.fields: tuple[str, ...] = tuple(model.model_fields)
        # `items`' function of rows, for each number of leading columns a statement shares
        self._dicts_of: dict[int, Callable[[Sequence[Any]], list[dict[str, Any]]]] = {}

    def items(self, rows: Sequence[Row[*tuple[Any, ...]]] | PageRows) -> list[dict[str, Any]]:
        """Dicts of the fields, in the schema's order, of `rows` (`Row`s, or a `PageRows` of
        tuples) whose leading columns are the schema's fields in its order, by name (columns
        past them are left out; fields past the columns the caller adds, in order): the rows
        of one statement, each as wide as the first. A statement whose columns are not in
        that order is an error, not a page of misnamed values."""
        if not rows:
            return []
        fields = self.fields
        columns = rows.columns if isinstance(rows, PageRows) else rows[0]._fields
        shared = min(len(columns), len(fields))
        if columns[:shared] != fields[:shared]:
            raise ValueError(f"columns {columns[:shared]} are not the fields {fields[:shared]}")
        dicts_of = self._dicts_of.get(shared)
        if dicts_of is None:
            dicts_of = self._dicts_of[shared] = _dicts_maker(fields[:shared])
        return dicts_of(rows)

    def item_json(self, item: dict[str, Any]) -> orjson.Fragment:
        """One of `items`' dicts as `response` writes it, for a page made of such JSON."""
        return orjson.Fragment(orjson.dumps(item, option=_PAGE_JSON))

    def response(
        self, items: Sequence[dict[str, Any] | orjson.Fragment], total: int, page: PageParams
    ) -> Response:
        """The page of `items` (dicts of the schema's fields, in its order, holding only
        values `_is_plain` allows; datetimes aware, or naive in UTC; or their `item_json`)
        as JSON."""
        listed = {"items": items, "total": total, "offset": page.offset, "limit": page.limit}
        return Response(orjson.dumps(listed, option=_PAGE_JSON), media_type="application/json")
