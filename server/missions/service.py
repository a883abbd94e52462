"""Rules of the missions domain: who sees, runs and changes which mission.

Access to a mission, strongest first:
- manage: an admin, a teacher of the mission's school, or the student who created it
  (while allowed `may_own_rovers`);
- drive: a student who is a member of one of its classes (`class_ids`);
- observe (read only): a member of one of its observer classes (any school), an observer
  in one of its classes, or its creator once no longer allowed.
Anyone else gets 404.
"""

from __future__ import annotations

import enum
from collections.abc import Hashable, Sequence
from functools import lru_cache
from operator import itemgetter
from typing import Any, Protocol

import orjson
from pydantic import TypeAdapter
from sqlalchemy.ext.asyncio import AsyncSession

from server.accounts.models import Role, User
from server.classes import repository as classes_repository
from server.core.change_counters import MISSIONS
from server.core.errors import Forbidden, Unprocessable
from server.core.pagination import PlainPage
from server.core.read_cache import page_of_kept_json
from server.missions import repository
from server.missions.errors import MissionBusy, MissionNotFound
from server.missions.models import Mission, MissionClass, MissionKind
from server.missions.schemas import MissionCreate, MissionUpdate
from server.missions.windows import Windows
from server.objectives.language import Objective, parse_objectives
from server.objectives.validate import objective_errors
from server.objectives.yardmap import yard_map
from server.rovers import repository as rovers_repository
from server.rovers.service import can_manage_rover
from server.runs import repository as runs_repository
from server.yards import repository as yards_repository
from server.yards.service import can_see_yard

# fields that have a value always: sending null for them in a PATCH is a 422
REQUIRED_FIELDS = frozenset(
    {"title", "description", "yard_id", "kind", "uplink_delay_s", "downlink_delay_s"}
    | {"class_ids", "observer_class_ids", "params", "objectives"}
)


class MissionAccess(enum.StrEnum):
    manage = "manage"
    drive = "drive"
    observe = "observe"


def may_create_missions(actor: User) -> bool:
    return actor.role in (Role.admin, Role.teacher) or (
        actor.role is Role.student and actor.may_own_rovers
    )


class MissionOwners(Protocol):
    """Whose a mission is: the `Mission`, or a row with these columns."""

    school_id: int
    created_by_id: int | None


def _manages(actor: User, mission: MissionOwners) -> bool:
    if actor.role is Role.admin:
        return True
    if actor.role is Role.teacher:
        return mission.school_id == actor.school_id
    return mission.created_by_id == actor.id and may_create_missions(actor)


async def mission_access(
    session: AsyncSession, actor: User, mission: Mission
) -> MissionAccess | None:
    if _manages(actor, mission):
        return MissionAccess.manage
    links = await repository.member_links(session, mission.id, actor.id)
    return access_through(actor, mission, [link.observer for link in links])


def access_through(
    actor: User, mission: MissionOwners, observer_links: list[bool]
) -> MissionAccess | None:
    """`mission_access` from what was read: the mission's owners and, for each of its class
    links through which `actor` takes part, whether it is an observer link."""
    if _manages(actor, mission):
        return MissionAccess.manage
    if actor.role is Role.student and any(not observer for observer in observer_links):
        return MissionAccess.drive
    if observer_links or mission.created_by_id == actor.id:
        return MissionAccess.observe
    return None


async def get_visible_mission(
    session: AsyncSession, actor: User, mission_id: int
) -> tuple[Mission, MissionAccess]:
    mission = await repository.get_mission(session, mission_id)
    access = None if mission is None else await mission_access(session, actor, mission)
    if mission is None or access is None:
        raise MissionNotFound()
    return mission, access


async def get_managed_mission(session: AsyncSession, actor: User, mission_id: int) -> Mission:
    mission, access = await get_visible_mission(session, actor, mission_id)
    if access is not MissionAccess.manage:
        raise Forbidden("You may not change this mission")
    return mission


async def list_visible_missions(
    session: AsyncSession, actor: User, offset: int, limit: int
) -> tuple[list[dict[str, Any]], int]:
    """Dicts with the fields of MissionPublic in its order (see repository.list_missions),
    each with its rover's name: one name for everyone, and students and observers may list
    no rovers. For `PlainPage`: the JSON fields are `orjson.Fragment`s of the JSON the
    schema writes of them, stored windows checked and shown as the schema has them (both
    lines; seconds as floats)."""
    rows, total = await repository.list_missions(session, actor, offset=offset, limit=limit)
    return _with_public_json(rows), total


async def list_visible_missions_json(
    session: AsyncSession, actor: User, offset: int, limit: int, page: PlainPage
) -> tuple[list[orjson.Fragment], int]:
    """`list_visible_missions`' rows as `page` writes each (`PlainPage.item_json`), and the
    total. A mission shows the same to everyone who sees it, so its JSON is kept in the
    database's cache (`server.core.read_cache`, while the `missions` counter holds): a page
    is its ids, read as every time, and the JSON kept of them."""

    async def read_ids() -> tuple[Sequence[Hashable], int]:
        return await repository.visible_mission_ids_page(session, actor, offset=offset, limit=limit)

    async def read_rows() -> tuple[list[dict[str, Any]], int]:
        return await list_visible_missions(session, actor, offset, limit)

    return await page_of_kept_json(
        session, MISSIONS, read_ids, read_rows, itemgetter("id"), page.item_json
    )


def _with_public_json(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """`rows` with their stored windows replaced by what MissionPublic writes (params and
    objectives come as what it writes, `repository.list_missions`)."""
    for row in rows:
        windows = row["windows"]
        if windows is not None:
            row["windows"] = _public_windows(windows)
    return rows


# stored windows as the schema has them (JSON null, as SQLAlchemy stores None: always open)
_STORED_WINDOWS: TypeAdapter[Windows | None] = TypeAdapter(Windows | None)


# missions share a few windows (a class's missions, one template's), and every list reads
# them again: each distinct text is read and written once, not once a row. The key is the
# stored text itself, so an edited mission's new text is a new key. Bounded in entries
# (a hundred bytes or so each)
@lru_cache(maxsize=256)
def _public_windows(text: str) -> orjson.Fragment | None:
    """The JSON `MissionPublic` writes of stored windows' `text` (None: null): both lines,
    seconds as floats, whatever shape they were stored in."""
    windows = _STORED_WINDOWS.validate_json(text)
    return None if windows is None else orjson.Fragment(windows.model_dump_json())


def _field_error(field: str, message: str) -> Unprocessable:
    return Unprocessable([{"loc": ["body", field], "msg": message, "type": "value_error"}])


async def _check_yard(session: AsyncSession, actor: User, school_id: int, yard_id: int) -> None:
    yard = await yards_repository.get_yard(session, yard_id)
    if yard is None or not can_see_yard(actor, yard) or yard.school_id not in (None, school_id):
        raise _field_error("yard_id", f"no yard {yard_id}")


async def _check_rover(
    session: AsyncSession,
    actor: User,
    school_id: int,
    kind: MissionKind,
    yard_id: int,
    rover_id: int | None,
) -> None:
    if rover_id is None:
        if kind is not MissionKind.teamsim:
            raise _field_error("rover_id", "a rover is required unless kind is teamsim")
        return
    rover = await rovers_repository.get_rover(session, rover_id)
    if rover is None or not can_manage_rover(actor, rover) or rover.school_id != school_id:
        raise _field_error("rover_id", f"no rover {rover_id}")
    if rover.yard_id != yard_id:
        raise _field_error(
            "rover_id", f"rover {rover_id} is in yard {rover.yard_id}, not {yard_id}"
        )


async def _check_classes(
    session: AsyncSession,
    actor: User,
    school_id: int,
    class_ids: list[int],
    observer_class_ids: list[int],
) -> None:
    both = set(class_ids) & set(observer_class_ids)
    if both:
        raise _field_error("observer_class_ids", f"classes {sorted(both)} are also in class_ids")
    found = {c.id: c for c in await classes_repository.get_classes(session, class_ids)}
    for class_id in class_ids:
        school_class = found.get(class_id)
        if school_class is None or school_class.school_id != school_id:
            raise _field_error("class_ids", f"no class {class_id} in this school")
        if actor.role is Role.student and not await classes_repository.is_member(
            session, class_id, actor.id
        ):
            raise _field_error("class_ids", f"you are not a member of class {class_id}")
    observers = await classes_repository.get_classes(session, observer_class_ids)
    missing = set(observer_class_ids) - {c.id for c in observers}
    if missing:
        raise _field_error("observer_class_ids", f"no classes {sorted(missing)}")


async def _check_objectives(
    session: AsyncSession, yard_id: int, kind: MissionKind, objectives: list[Objective]
) -> list[dict[str, Any]]:
    """The objectives as stored JSON, once they fit the yard's map and the mission's kind."""
    yard = await yards_repository.get_yard(session, yard_id)
    assert yard is not None  # checked by _check_yard, or the mission's own
    errors = objective_errors(objectives, yard_map(yard.document), kind.value)
    if errors:
        raise Unprocessable(errors)
    return [o.model_dump(mode="json", exclude_none=True) for o in objectives]


def _links(class_ids: list[int], observer_class_ids: list[int]) -> list[MissionClass]:
    return [MissionClass(class_id=c, observer=False) for c in class_ids] + [
        MissionClass(class_id=c, observer=True) for c in observer_class_ids
    ]


def _windows_json(windows: Any) -> dict[str, Any] | None:
    return None if windows is None else windows.model_dump(mode="json")


async def create_mission(session: AsyncSession, actor: User, data: MissionCreate) -> Mission:
    if not may_create_missions(actor):
        raise Forbidden("Your teacher has not allowed you to create missions")
    school_id = actor.school_id
    await _check_yard(session, actor, school_id, data.yard_id)
    await _check_rover(session, actor, school_id, data.kind, data.yard_id, data.rover_id)
    await _check_classes(session, actor, school_id, data.class_ids, data.observer_class_ids)
    objectives = await _check_objectives(session, data.yard_id, data.kind, data.objectives)
    mission = Mission(
        school_id=school_id,
        created_by_id=actor.id,
        title=data.title,
        description=data.description,
        kind=data.kind,
        yard_id=data.yard_id,
        rover_id=data.rover_id,
        uplink_delay_s=data.uplink_delay_s,
        downlink_delay_s=data.downlink_delay_s,
        windows=_windows_json(data.windows),
        uplink_bandwidth_bps=data.uplink_bandwidth_bps,
        downlink_bandwidth_bps=data.downlink_bandwidth_bps,
        message_ttl_s=data.message_ttl_s,
        params=data.params,
        objectives=objectives,
        template=data.template,
        class_links=_links(data.class_ids, data.observer_class_ids),
    )
    session.add(mission)
    await session.flush()
    return mission


async def update_mission(
    session: AsyncSession, actor: User, mission_id: int, data: MissionUpdate
) -> Mission:
    mission = await get_managed_mission(session, actor, mission_id)
    changes = data.model_dump(exclude_unset=True)
    for field in sorted(REQUIRED_FIELDS & {k for k, v in changes.items() if v is None}):
        raise _field_error(field, "may not be null")
    kind = changes.get("kind", mission.kind)
    yard_id = changes.get("yard_id", mission.yard_id)
    rover_id = changes.get("rover_id", mission.rover_id)
    if "yard_id" in changes:
        await _check_yard(session, actor, mission.school_id, yard_id)
    if {"kind", "yard_id", "rover_id"} & set(changes):
        await _check_rover(session, actor, mission.school_id, kind, yard_id, rover_id)
    if {"kind", "yard_id", "objectives"} & set(changes):
        objectives = data.objectives
        if objectives is None:
            objectives = parse_objectives(mission.objectives)
        mission.objectives = await _check_objectives(session, yard_id, kind, objectives)
    if {"class_ids", "observer_class_ids"} & set(changes):
        class_ids = changes.get("class_ids", mission.class_ids)
        observer_class_ids = changes.get("observer_class_ids", mission.observer_class_ids)
        await _check_classes(session, actor, mission.school_id, class_ids, observer_class_ids)
        mission.class_links = _links(class_ids, observer_class_ids)
        await session.flush()  # the old links go before the new ones arrive
    for field in (
        "title",
        "description",
        "kind",
        "yard_id",
        "rover_id",
        "uplink_delay_s",
        "downlink_delay_s",
        "uplink_bandwidth_bps",
        "downlink_bandwidth_bps",
        "message_ttl_s",
        "params",
    ):
        if field in changes:
            setattr(mission, field, changes[field])
    if "windows" in changes:
        mission.windows = _windows_json(data.windows)
    await session.flush()
    return mission


async def delete_mission(session: AsyncSession, actor: User, mission_id: int) -> None:
    mission = await get_managed_mission(session, actor, mission_id)
    if await runs_repository.active_runs_of_mission(session, mission.id):
        raise MissionBusy()
    await session.delete(mission)
    await session.flush()


async def duplicate_mission(session: AsyncSession, actor: User, mission_id: int) -> Mission:
    """A copy of a mission the actor manages, titled "… (copy)", with the same classes; the
    copy has no runs (a teacher edits it for the next lesson)."""
    mission = await get_managed_mission(session, actor, mission_id)
    copy = Mission(
        school_id=mission.school_id,
        created_by_id=actor.id,
        title=f"{mission.title} (copy)"[:200],
        description=mission.description,
        kind=mission.kind,
        yard_id=mission.yard_id,
        rover_id=mission.rover_id,
        uplink_delay_s=mission.uplink_delay_s,
        downlink_delay_s=mission.downlink_delay_s,
        windows=mission.windows,
        uplink_bandwidth_bps=mission.uplink_bandwidth_bps,
        downlink_bandwidth_bps=mission.downlink_bandwidth_bps,
        message_ttl_s=mission.message_ttl_s,
        params=dict(mission.params),
        class_links=_links(mission.class_ids, mission.observer_class_ids),
    )
    session.add(copy)
    await session.flush()
    return copy
