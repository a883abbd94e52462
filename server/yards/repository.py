"""Queries of the yards domain."""

from __future__ import annotations

from sqlalchemy import Integer, Text, bindparam, cast, select, union_all
from sqlalchemy.ext.asyncio import AsyncSession

from server.core.pagination import PageRows, count_of, paged, read_page
from server.yards.models import Yard


async def get_yard(session: AsyncSession, yard_id: int) -> Yard | None:
    return await session.get(Yard, yard_id)


async def get_yard_by_name(session: AsyncSession, name: str) -> Yard | None:
    return await session.scalar(select(Yard).where(Yard.name == name))


async def yards_by_name(session: AsyncSession, names: list[str]) -> dict[str, Yard]:
    rows = await session.scalars(select(Yard).where(Yard.name.in_(names)))
    return {yard.name: yard for yard in rows}


# the statements of `list_yards` (every yard; the shared ones and a school's), built once.
# A document is read as its stored text, which is compact JSON as orjson writes it: every
# write goes through the engine's JSON serializer (orjson, `server.core.database`), and
# migration 0005 rewrote the rows stored before that. It is named `map`, as the list shows it
_ALL_YARDS = select(
    *(
        cast(column, Text).label("map") if column.name == "document" else column
        for column in Yard.__table__.columns
    )
)
# a school's view: the shared yards, then the school's own, each in the order of the index
# on `school_id` (by id within a school), merged by id: no sort of their rows (the two as
# one condition, `IS NULL OR = ?`, collected both sets and sorted them)
_SCHOOL_YARDS = union_all(
    _ALL_YARDS.where(Yard.school_id.is_(None)),
    _ALL_YARDS.where(Yard.school_id == bindparam("school_id", type_=Integer)),
).subquery("visible")
_YARDS = {
    True: (paged(_ALL_YARDS.order_by(Yard.id)), count_of(_ALL_YARDS)),
    False: (
        paged(select(*_SCHOOL_YARDS.c).order_by(_SCHOOL_YARDS.c.id)),
        count_of(select(*_SCHOOL_YARDS.c)),
    ),
}


async def list_yards(
    session: AsyncSession, *, school_id: int | None, everything: bool, offset: int, limit: int
) -> tuple[PageRows, int]:
    """Shared yards and those of `school_id`; every yard when `everything`: rows with the
    columns of `yards`, the document as its stored text (JSON as orjson writes it) named
    `map`."""
    page, count = _YARDS[everything]
    params = {"school_id": school_id}
    return await read_page(session, page, count, params, offset=offset, limit=limit)


async def yard_names(session: AsyncSession) -> list[str]:
    return list(await session.scalars(select(Yard.name).order_by(Yard.name)))
