"""Paginated lists: `?offset=&limit=` in, `{"items", "total", "offset", "limit"}` out."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated, Any, Generic, TypeVar

from fastapi import Depends, Query
from pydantic import BaseModel
from sqlalchemy import Select, func, select
from sqlalchemy.ext.asyncio import AsyncSession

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
