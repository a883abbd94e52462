"""Missions: what a class drives, where, with which rover, across which link."""

from __future__ import annotations

from collections.abc import Hashable

from fastapi import APIRouter, Request, Response, status
from pydantic import TypeAdapter
from sqlalchemy.ext.asyncio import AsyncSession

from server.accounts.models import User
from server.classes.schemas import IdPath
from server.core.fast_reads import FastRead
from server.core.pagination import DEFAULT_LIMIT, Limit, Offset, plain_page
from server.core.read_cache import Read
from server.deps import CurrentUser, SessionDep, cached_principal, resolve_principal
from server.missions import service
from server.missions.schemas import MissionCreate, MissionList, MissionPublic, MissionUpdate
from server.runtime import runtime_of

router = APIRouter(prefix="/api/missions", tags=["missions"])
_MISSION_LIST = TypeAdapter(MissionList)


@router.post("", response_model=MissionPublic, status_code=status.HTTP_201_CREATED)
async def create_mission(
    body: MissionCreate, session: SessionDep, user: CurrentUser
) -> MissionPublic:
    """Teachers and admins; students whom a teacher allowed, for missions of their own."""
    return MissionPublic.model_validate(await service.create_mission(session, user, body))


@router.get("", response_model=MissionList)
async def list_missions(
    request: Request, offset: Offset = 0, limit: Limit = DEFAULT_LIMIT
) -> Response:
    """Teachers: their school's; students: their classes' and their own; observers: the
    missions their classes observe."""
    # the busiest read of the API (the missions and runs views load it, a whole class at
    # once; see bench/api.py): most requests never get here but are answered by
    # `cached_mission_list` before routing. FastAPI spends about 30 us on each dependency,
    # more than the cached answer costs, so this one resolves its caller and cache itself.
    user = (await resolve_principal(request)).user
    read_cache = runtime_of(request).read_cache
    # answered from the read cache until a table it comes from changes; only a miss opens a
    # session
    key, read = _mission_list_read(user, offset, limit)
    body = await read_cache.fetch(key, service.MISSION_LIST_TABLES, read)
    return Response(body, media_type="application/json")


def cached_mission_list(request: Request) -> bytes | None:
    """`list_missions`'s answer from the caches alone, or None for the route to answer: the
    `FastRead` of `GET /api/missions` (see `server.core.fast_reads`)."""
    page = plain_page(request.scope["query_string"])
    principal = None if page is None else cached_principal(request)
    if page is None or principal is None:
        return None
    read_cache = runtime_of(request).read_cache
    key, read = _mission_list_read(principal.user, *page)
    return read_cache.fetch_cached(key, service.MISSION_LIST_TABLES, read)


def _mission_list_read(user: User, offset: int, limit: int) -> tuple[Hashable, Read]:
    """The read cache's key for one page of `user`'s mission list, and how to read it."""

    async def read(session: AsyncSession) -> bytes:
        rows, total = await service.list_visible_missions(session, user, offset, limit)
        # one validation of the whole page (the rows are plain dicts), one serialization
        listed = {"items": rows, "total": total, "offset": offset, "limit": limit}
        return _MISSION_LIST.dump_json(_MISSION_LIST.validate_python(listed))

    return ("missions", user.id, user.role, user.school_id, offset, limit), read


FAST_READS = {
    router.prefix: FastRead(
        next(route for route in router.routes if getattr(route, "name", None) == "list_missions"),
        cached_mission_list,
    )
}


@router.get("/{mission_id}", response_model=MissionPublic)
async def get_mission(mission_id: IdPath, session: SessionDep, user: CurrentUser) -> MissionPublic:
    mission, _access = await service.get_visible_mission(session, user, mission_id)
    return MissionPublic.model_validate(mission)


@router.patch("/{mission_id}", response_model=MissionPublic)
async def update_mission(
    mission_id: IdPath, body: MissionUpdate, session: SessionDep, user: CurrentUser
) -> MissionPublic:
    """Only the fields sent change; `null` clears `windows`, `rover_id` (teamsim) and the
    optional link limits."""
    return MissionPublic.model_validate(
        await service.update_mission(session, user, mission_id, body)
    )


@router.post(
    "/{mission_id}/duplicate", response_model=MissionPublic, status_code=status.HTTP_201_CREATED
)
async def duplicate_mission(
    mission_id: IdPath, session: SessionDep, user: CurrentUser
) -> MissionPublic:
    """Those who may change a mission may copy it (403 for its drivers and observers)."""
    return MissionPublic.model_validate(await service.duplicate_mission(session, user, mission_id))


@router.delete("/{mission_id}", status_code=status.HTTP_204_NO_CONTENT)
async def delete_mission(mission_id: IdPath, session: SessionDep, user: CurrentUser) -> None:
    """Refused (409) while a run is active; deletes its finished runs too."""
    await service.delete_mission(session, user, mission_id)
