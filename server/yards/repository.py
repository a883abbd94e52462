"""Queries of the yards domain."""

from __future__ import annotations

from sqlalchemy import or_, select
from sqlalchemy.ext.asyncio import AsyncSession

from server.core.pagination import fetch_page
from server.yards.models import Yard


async def get_yard(session: AsyncSession, yard_id: int) -> Yard | None:
    return await session.get(Yard, yard_id)


async def get_yard_by_name(session: AsyncSession, name: str) -> Yard | None:
    return await session.scalar(select(Yard).where(Yard.name == name))


async def yards_by_name(session: AsyncSession, names: list[str]) -> dict[str, Yard]:
    rows = await session.scalars(select(Yard).where(Yard.name.in_(names)))
    return {yard.name: yard for yard in rows}


async def list_yards(
    session: AsyncSession, *, school_id: int | None, everything: bool, offset: int, limit: int
) -> tuple[list[Yard], int]:
    """Shared yards and those of `school_id`; every yard when `everything`."""
    query = select(Yard)
    if not everything:
        query = query.where(or_(Yard.school_id.is_(None), Yard.school_id == school_id))
    return await fetch_page(session, query.order_by(Yard.id), offset=offset, limit=limit)


async def yard_names(session: AsyncSession) -> list[str]:
    return list(await session.scalars(select(Yard.name).order_by(Yard.name)))
