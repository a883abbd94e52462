"""Queries of the rovers domain."""

from __future__ import annotations

from sqlalchemy import select
from sqlalchemy.ext.asyncio import AsyncSession

from server.core.pagination import fetch_page
from server.rovers.models import Rover


async def get_rover(session: AsyncSession, rover_id: int) -> Rover | None:
    return await session.get(Rover, rover_id)


async def names_of_rovers(session: AsyncSession, rover_ids: set[int]) -> dict[int, str]:
    """{rover id: name} of these rovers (one query; none for an empty set)."""
    if not rover_ids:
        return {}
    found = await session.execute(select(Rover.id, Rover.name).where(Rover.id.in_(rover_ids)))
    return {rover_id: name for rover_id, name in found.all()}


async def get_rover_by_token_hash(session: AsyncSession, token_hash: str) -> Rover | None:
    return await session.scalar(select(Rover).where(Rover.token_hash == token_hash))


async def get_rover_by_name(session: AsyncSession, school_id: int, name: str) -> Rover | None:
    return await session.scalar(
        select(Rover).where(Rover.school_id == school_id, Rover.name == name)
    )


async def list_rovers(
    session: AsyncSession,
    *,
    school_id: int | None,
    owner_id: int | None,
    offset: int,
    limit: int,
) -> tuple[list[Rover], int]:
    query = select(Rover)
    if school_id is not None:
        query = query.where(Rover.school_id == school_id)
    if owner_id is not None:
        query = query.where(Rover.owner_id == owner_id)
    return await fetch_page(session, query.order_by(Rover.id), offset=offset, limit=limit)
