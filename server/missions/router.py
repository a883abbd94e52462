"""Missions: what a class drives, where, with which rover, across which link."""

from __future__ import annotations

from fastapi import APIRouter, Response, status

from server.classes.schemas import IdPath
from server.core.pagination import PageDep, PlainPage
from server.deps import CurrentUser, SessionDep
from server.missions import service
from server.missions.models import Mission
from server.missions.schemas import MissionCreate, MissionList, MissionPublic, MissionUpdate
from server.rovers import repository as rovers_repository

router = APIRouter(prefix="/api/missions", tags=["missions"])
_MISSION_PAGE = PlainPage(MissionPublic)


async def _public(session: SessionDep, mission: Mission) -> MissionPublic:
    """The mission as the API shows it, with its rover's name (as in the list)."""
    public = MissionPublic.model_validate(mission)
    if mission.rover_id is not None:
        names = await rovers_repository.names_of_rovers(session, {mission.rover_id})
        public.rover_name = names.get(mission.rover_id)
    return public


@router.post("", response_model=MissionPublic, status_code=status.HTTP_201_CREATED)
async def create_mission(
    body: MissionCreate, session: SessionDep, user: CurrentUser
) -> MissionPublic:
    """Teachers and admins; students whom a teacher allowed, for missions of their own."""
    return await _public(session, await service.create_mission(session, user, body))


@router.get("", response_model=MissionList)
async def list_missions(session: SessionDep, user: CurrentUser, page: PageDep) -> Response:
    """Teachers: their school's; students: their classes' and their own; observers: the
    missions their classes observe."""
    # each mission's JSON, kept between requests (the busiest read of the API: the missions
    # and runs views load it, a whole class at once)
    items, total = await service.list_visible_missions_json(
        session, user, page.offset, page.limit, _MISSION_PAGE
    )
    return _MISSION_PAGE.response(items, total, page)


@router.get("/{mission_id}", response_model=MissionPublic)
async def get_mission(mission_id: IdPath, session: SessionDep, user: CurrentUser) -> MissionPublic:
    mission, _access = await service.get_visible_mission(session, user, mission_id)
    return await _public(session, mission)


@router.patch("/{mission_id}", response_model=MissionPublic)
async def update_mission(
    mission_id: IdPath, body: MissionUpdate, session: SessionDep, user: CurrentUser
) -> MissionPublic:
    """Only the fields sent change; `null` clears `windows`, `rover_id` (teamsim) and the
    optional link limits."""
    return await _public(session, await service.update_mission(session, user, mission_id, body))


@router.post(
    "/{mission_id}/duplicate", response_model=MissionPublic, status_code=status.HTTP_201_CREATED
)
async def duplicate_mission(
    mission_id: IdPath, session: SessionDep, user: CurrentUser
) -> MissionPublic:
    """Those who may change a mission may copy it (403 for its drivers and observers)."""
    return await _public(session, await service.duplicate_mission(session, user, mission_id))


@router.delete("/{mission_id}", status_code=status.HTTP_204_NO_CONTENT)
async def delete_mission(mission_id: IdPath, session: SessionDep, user: CurrentUser) -> None:
    """Refused (409) while a run is active; deletes its finished runs too."""
    await service.delete_mission(session, user, mission_id)
