"""Rovers: registration (the token shown once), listing, token rotation, removal."""

from __future__ import annotations

from fastapi import APIRouter, Request, Response, status

from server.classes.schemas import IdPath
from server.core.pagination import PageDep, PlainPage
from server.deps import CurrentUser, SessionDep
from server.rovers import service
from server.rovers.models import Rover
from server.rovers.schemas import RoverCreate, RoverList, RoverPublic, RoverWithToken
from server.runtime import runtime_of

router = APIRouter(prefix="/api/rovers", tags=["rovers"])
# the JSON of `RoverList`, of rows already of their fields' types
_ROVER_PAGE = PlainPage(RoverPublic)


def _public(request: Request, rover: Rover) -> RoverPublic:
    """The rover with whether its daemon holds a link to this server right now."""
    online = rover.id in runtime_of(request).hub.rovers
    return RoverPublic.model_validate(rover).model_copy(update={"online": online})


def _with_token(rover: Rover, token: str) -> RoverWithToken:
    return RoverWithToken(**RoverPublic.model_validate(rover).model_dump(), token=token)


@router.post("", response_model=RoverWithToken, status_code=status.HTTP_201_CREATED)
async def register_rover(
    body: RoverCreate, session: SessionDep, user: CurrentUser
) -> RoverWithToken:
    """Teachers and admins, or a student allowed to own rovers. The `token` is shown only in
    this answer; the rover daemon presents it to `/ws/rover`."""
    rover, token = await service.register_rover(session, user, body)
    return _with_token(rover, token)


@router.get("", response_model=RoverList)
async def list_rovers(
    request: Request, session: SessionDep, user: CurrentUser, page: PageDep
) -> Response:
    """Teachers: their school's rovers; students: the rovers they own."""
    rows, total = await service.list_visible_rovers(session, user, page.offset, page.limit)
    online = runtime_of(request).hub.rovers
    items = _ROVER_PAGE.items(rows)
    for item in items:
        item["online"] = item["id"] in online  # (the schema's last field)
    return _ROVER_PAGE.response(items, total, page)


@router.get("/{rover_id}", response_model=RoverPublic)
async def get_rover(
    rover_id: IdPath, request: Request, session: SessionDep, user: CurrentUser
) -> RoverPublic:
    return _public(request, await service.get_visible_rover(session, user, rover_id))


@router.post("/{rover_id}/token", response_model=RoverWithToken)
async def rotate_token(rover_id: IdPath, session: SessionDep, user: CurrentUser) -> RoverWithToken:
    """A new token, shown once; the old one stops working at once."""
    rover, token = await service.rotate_token(session, user, rover_id)
    return _with_token(rover, token)


@router.delete("/{rover_id}", status_code=status.HTTP_204_NO_CONTENT)
async def delete_rover(rover_id: IdPath, session: SessionDep, user: CurrentUser) -> None:
    """Refused (409) while a run drives it."""
    await service.delete_rover(session, user, rover_id)
