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


class Page(BaseModel, Generic[T]):
    items: list[T]
    total: int
    offset: int
    limit: int
