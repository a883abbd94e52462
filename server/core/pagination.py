"""Paginated lists: `?offset=&limit=` in, `{"items", "total", "offset", "limit"}` out."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated, Any, Generic, TypeVar

from fastapi import Depends, Query, Response
from pydantic import BaseModel, TypeAdapter
from sqlalchemy import Integer, Row, Select, bindparam, func, select
from sqlalchemy.ext.asyncio import AsyncSession
from sqlalchemy.orm import Session

from server.core.rows import execute_rows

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


async def read_page(
    session: AsyncSession,
    page: Select[*tuple[Any, ...]],
    count: Select[int],
    params: dict[str, Any],
    *,
    offset: int,
    limit: int,
) -> tuple[list[Row[*tuple[Any, ...]]], int]:
    """A page of plain rows (no ORM objects) of the statement `page` (built once with
    `paged`, the rest of its parameters in `params`) and the list's length, `count` run only
    for a full page (as `fetch_page`). Run on the session's connection below the ORM, both
    statements in one call into it: a statement built once skips building and hashing it,
    and rows skip the ORM's objects, which cost more than the query on a short list."""
    return await session.run_sync(_read_page, page, count, params, offset, limit)


def _read_page(
    session: Session,
    page: Select[*tuple[Any, ...]],
    count: Select[int],
    params: dict[str, Any],
    offset: int,
    limit: int,
) -> tuple[list[Row[*tuple[Any, ...]]], int]:
    connection = session.connection()
    rows = execute_rows(connection, page, {**params, "offset": offset, "limit": limit})
    total = implied_total(offset, limit, len(rows))
    if total is None:
        total = int(execute_rows(connection, count, params)[0][0] or 0)
    return rows, total


def page_response(
    adapter: TypeAdapter[Any], items: list[Any], total: int, page: PageParams
) -> Response:
    """The JSON of a page whose `items` are rows (or objects) with the fields of the page's
    item schema: one validation of the whole page against `adapter` (a `Page[...]`, which the
    route names as its `response_model`), one serialization, instead of a model built per
    item and the page validated again by FastAPI."""
    listed = {"items": items, "total": total, "offset": page.offset, "limit": page.limit}
    body = adapter.dump_json(adapter.validate_python(listed, from_attributes=True))
    return Response(body, media_type="application/json")
