"""Rules of the rovers domain.

Teachers manage their school's rovers, admins every rover; a student whom a teacher allowed
(`may_own_rovers`) registers and manages rovers of their own. A rover's token is shown once
and stored as its SHA-256; it opens nothing but `/ws/rover`.
"""

from __future__ import annotations

from sqlalchemy.exc import IntegrityError
from sqlalchemy.ext.asyncio import AsyncSession

from server.accounts import repository as accounts_repository
from server.accounts.errors import SchoolNotFound
from server.accounts.models import Role, User
from server.core.database import utcnow
from server.core.errors import Forbidden, Unprocessable
from server.core.pagination import PageRows
from server.core.security import new_token, token_digest
from server.rovers import repository
from server.rovers.errors import BadRoverToken, RoverBusy, RoverNameTaken, RoverNotFound
from server.rovers.models import Rover
from server.rovers.schemas import RoverCreate
from server.runs import repository as runs_repository
from server.yards import repository as yards_repository
from server.yards import service as yards
from server.yards.errors import YardNotFound
from server.yards.models import Yard

# at most this often is a rover's last-seen time written [s]
LAST_SEEN_RESOLUTION_S = 30.0


def may_register_rovers(actor: User) -> bool:
    return actor.role in (Role.admin, Role.teacher) or (
        actor.role is Role.student and actor.may_own_rovers
    )


def can_see_rover(actor: User, rover: Rover) -> bool:
    if actor.role is Role.admin:
        return True
    if actor.role is Role.teacher:
        return rover.school_id == actor.school_id
    return rover.owner_id == actor.id


def can_manage_rover(actor: User, rover: Rover) -> bool:
    if actor.role in (Role.admin, Role.teacher):
        return can_see_rover(actor, rover)
    return rover.owner_id == actor.id and actor.role is Role.student and actor.may_own_rovers


def _field_error(field: str, message: str) -> Unprocessable:
    return Unprocessable([{"loc": ["body", field], "msg": message, "type": "value_error"}])


async def register_rover(
    session: AsyncSession, actor: User | None, data: RoverCreate, school_id: int | None = None
) -> tuple[Rover, str]:
    """A new rover and its raw token. `actor` None is the command line (any yard; the
    rover's school is `school_id`, else the yard's, else the first school)."""
    if actor is not None and not may_register_rovers(actor):
        raise Forbidden("Your teacher has not allowed you to register rovers")
    yard = await _yard_for(session, actor, data.yard_id)
    if actor is not None:
        school_id = actor.school_id
    elif school_id is None:
        school_id = yard.school_id or 1
    elif await accounts_repository.get_school(session, school_id) is None:
        raise SchoolNotFound(f"School {school_id} not found")
    if yard.school_id not in (None, school_id):
        raise _field_error("yard_id", "the yard belongs to another school")
    if await repository.get_rover_by_name(session, school_id, data.name):
        raise RoverNameTaken()
    raw = new_token()
    rover = Rover(
        name=data.name,
        yard_id=yard.id,
        school_id=school_id,
        owner_id=actor.id if actor else None,
        token_hash=token_digest(raw),
    )
    session.add(rover)
    try:
        await session.flush()
    except IntegrityError as exc:
        raise RoverNameTaken() from exc
    return rover, raw


async def _yard_for(session: AsyncSession, actor: User | None, yard_id: int) -> Yard:
    try:
        if actor is None:
            yard = await yards_repository.get_yard(session, yard_id)
            if yard is None:
                raise YardNotFound()
            return yard
        return await yards.get_visible_yard(session, actor, yard_id)
    except YardNotFound as exc:
        raise _field_error("yard_id", f"no yard {yard_id}") from exc


async def get_visible_rover(session: AsyncSession, actor: User, rover_id: int) -> Rover:
    rover = await repository.get_rover(session, rover_id)
    if rover is None or not can_see_rover(actor, rover):
        raise RoverNotFound()
    return rover


async def get_managed_rover(session: AsyncSession, actor: User, rover_id: int) -> Rover:
    rover = await get_visible_rover(session, actor, rover_id)
    if not can_manage_rover(actor, rover):
        raise Forbidden("You may not change this rover")
    return rover


async def list_visible_rovers(
    session: AsyncSession, actor: User, offset: int, limit: int
) -> tuple[PageRows, int]:
    """A page of the rovers `actor` sees, as rows (`repository.ROVER_LIST_COLUMNS`)."""
    if actor.role is Role.admin:
        return await repository.list_rovers(
            session, school_id=None, owner_id=None, offset=offset, limit=limit
        )
    if actor.role is Role.teacher:
        return await repository.list_rovers(
            session, school_id=actor.school_id, owner_id=None, offset=offset, limit=limit
        )
    return await repository.list_rovers(
        session, school_id=None, owner_id=actor.id, offset=offset, limit=limit
    )


async def rotate_token(session: AsyncSession, actor: User, rover_id: int) -> tuple[Rover, str]:
    """A new token for the rover; the old one stops working at once."""
    rover = await get_managed_rover(session, actor, rover_id)
    raw = new_token()
    rover.token_hash = token_digest(raw)
    await session.flush()
    return rover, raw


async def delete_rover(session: AsyncSession, actor: User, rover_id: int) -> None:
    """Refused (409) while a run drives it; its missions keep going without a rover."""
    rover = await get_managed_rover(session, actor, rover_id)
    if await runs_repository.active_run_on_rover(session, rover.id) is not None:
        raise RoverBusy("The rover is driven by an active run; end it first")
    await session.delete(rover)
    await session.flush()


async def authenticate_rover(session: AsyncSession, raw_token: str) -> Rover:
    """The rover whose token this is (what `/ws/rover` calls); `Unauthorized` otherwise.

    Updates `last_seen_at` (at most every LAST_SEEN_RESOLUTION_S); the caller's unit of work
    commits it.
    """
    rover = await repository.get_rover_by_token_hash(session, token_digest(raw_token))
    if rover is None:
        raise BadRoverToken()
    now = utcnow()
    if rover.last_seen_at is None or (
        (now - rover.last_seen_at).total_seconds() > LAST_SEEN_RESOLUTION_S
    ):
        rover.last_seen_at = now
    return rover
