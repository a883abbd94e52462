"""Paginated lists: `?offset=&limit=` in, `{"items", "total", "offset", "limit"}` out."""

from __future__ import annotations

from typing import Annotated, Generic, TypeVar

from fastapi import Depends, Query
from pydantic import BaseModel

T = TypeVar("T")


class PageParams(BaseModel):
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


def plain_page(query_string: bytes) -> tuple[int, int] | None:
    """(offset, limit) of a query string that holds nothing but valid ones, each at most
    once, as plain digits; else None, and the route's own validation must answer (with its
    422 naming what is wrong). For reads answered before routing, `server.core.fast_reads`."""
    page = {"offset": 0, "limit": DEFAULT_LIMIT}
    seen: set[str] = set()
    for pair in query_string.split(b"&") if query_string else ():
        name, equals, value = pair.decode("latin-1").partition("=")
        if name not in page or name in seen or not equals:
            return None
        if not (value.isascii() and value.isdigit() and len(value) <= 7):
            return None
        seen.add(name)
        page[name] = int(value)
    offset, limit = page["offset"], page["limit"]
    if offset > MAX_OFFSET or not 1 <= limit <= MAX_LIMIT:
        return None
    return offset, limit


class Page(BaseModel, Generic[T]):
    items: list[T]
    total: int
    offset: int
    limit: int
