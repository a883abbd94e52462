"""Queries of the rovers domain."""

from __future__ import annotations

from functools import cache
from typing import Any

from sqlalchemy import Integer, Select, bindparam, select
from sqlalchemy.ext.asyncio import AsyncSession

from server.core.pagination import PageRows, count_of, paged, read_page
from server.rovers.models import Rover

# what a list of rovers shows (never the token's hash)
ROVER_LIST_COLUMNS = (
    Rover.id,
    Rover.name,
    Rover.yard_id,
    Rover.school_id,
    Rover.owner_id,
    Rover.created_at,
    Rover.last_seen_at,
)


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


# the statements of `list_rovers`, built once for each filter and bound at each call
@cache
def _rovers(by_school: bool, by_owner: bool) -> tuple[Select[*tuple[Any, ...]], Select[int]]:
    query = select(*ROVER_LIST_COLUMNS)
    if by_school:
        query = query.where(Rover.school_id == bindparam("school_id", type_=Integer))
    if by_owner:
        query = query.where(Rover.owner_id == bindparam("owner_id", type_=Integer))
    return paged(query.order_by(Rover.id)), count_of(query)


async def list_rovers(
    session: AsyncSession,
    *,
    school_id: int | None,
    owner_id: int | None,
    offset: int,
    limit: int,
) -> tuple[PageRows, int]:
    """A page of rovers as rows of `ROVER_LIST_COLUMNS`: of `school_id`, of `owner_id`."""
    page, count = _rovers(school_id is not None, owner_id is not None)
    params = {"school_id": school_id, "owner_id": owner_id}
    return await read_page(session, page, count, params, offset=offset, limit=limit)
