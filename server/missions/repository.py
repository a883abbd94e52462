"""Queries of the missions domain, including who sees which mission."""

from __future__ import annotations

from functools import cache
from typing import Any

import orjson
from sqlalchemy import (
    ColumnElement,
    CompoundSelect,
    Integer,
    Select,
    String,
    Text,
    bindparam,
    case,
    cast,
    func,
    literal_column,
    null,
    select,
    type_coerce,
    union,
)
from sqlalchemy.ext.asyncio import AsyncSession
from sqlalchemy.orm import selectinload
from sqlalchemy.types import TypeDecorator

from server.accounts.models import Role, User
from server.classes.models import ClassMember
from server.classes.repository import member_class_ids
from server.core.pagination import PlainPage, page_datetime, read_page_rows
from server.core.unit_of_work import read_values
from server.missions.models import Mission, MissionClass
from server.missions.schemas import MissionPublic
from server.rovers.models import Rover


async def get_mission(session: AsyncSession, mission_id: int) -> Mission | None:
    return await session.scalar(
        select(Mission)
        .where(Mission.id == mission_id)
        .options(selectinload(Mission.class_links))
        .execution_options(populate_existing=True)
    )


def linked_mission_ids(user_id: int | ColumnElement[int], *, observer_only: bool) -> Select[int]:
    """Ids of the missions linked to a class `user_id` (or a bind parameter) is a member of
    (only as observers when `observer_only`)."""
    query = select(MissionClass.mission_id).where(
        MissionClass.class_id.in_(member_class_ids(user_id))
    )
    if observer_only:
        query = query.where(MissionClass.observer.is_(True))
    return query


# who asks, in the statements of `list_missions`
ACTOR_ID = bindparam("actor_id", type_=Integer)
SCHOOL_ID = bindparam("school_id", type_=Integer)


def visible_mission_ids(role: Role) -> Select[int] | CompoundSelect:
    """The ids of the missions an actor of `role` sees, the actor being `ACTOR_ID` of
    `SCHOOL_ID` (see `service.mission_access`), as one column `id`: the missions of the
    actor's classes beside their own (a teacher: their school's), as a UNION of two index
    searches. (As `own OR id IN (linked)` SQLite merged the two indexes and sorted what
    they found: five times the cost, on every list.)"""
    if role is Role.admin:
        return select(Mission.id)
    linked = (
        select(MissionClass.mission_id.label("id"))
        .join(ClassMember, ClassMember.class_id == MissionClass.class_id)
        .where(ClassMember.user_id == ACTOR_ID)
    )
    if role is Role.teacher:
        own = select(Mission.id).where(Mission.school_id == SCHOOL_ID)
    else:
        own = select(Mission.id).where(Mission.created_by_id == ACTOR_ID)
    return union(linked, own)


def _class_links() -> Any:
    """The ids of the mission's class links as one text, an observer link's id negated
    ("3,-7"; None: none): the page brings them along, one subquery for both lists."""
    signed = case((MissionClass.observer, -MissionClass.class_id), else_=MissionClass.class_id)
    # the separator written into the SQL: given as a str, SQLAlchemy renders it into the
    # statement's text again at every execution (a "literal_execute" parameter)
    separator: Any = literal_column("','")
    return (
        select(func.aggregate_strings(cast(signed, String), separator))
        .where(MissionClass.mission_id == Mission.id)
        .scalar_subquery()
    )


class _StoredJSONText(TypeDecorator[orjson.Fragment]):
    """A JSON column that is never NULL (`params`, `objectives`), read as an
    `orjson.Fragment` of its stored text: JSON as orjson writes it (the engine's serializer,
    and migration 0007 for the rows stored before), so what MissionPublic writes of it, with
    no parse and no second writing, and made as each row is read (no pass over the page)."""

    impl = Text
    cache_ok = True

    def result_processor(self, dialect: Any, coltype: Any) -> Any:
        return orjson.Fragment  # (a NULL would be an error here, never a wrong answer)


_STORED_JSON = _StoredJSONText()


# list_missions' statements are built once per role and bound at each call: building them
# cost more than running them. The page's columns come in `MissionPublic`'s order; the JSON
# columns as their stored text (see `list_missions`).
@cache
def _page_of_missions(role: Role) -> Select[Any]:
    table = Mission.__table__
    return (
        select(
            *(table.c[name] for name in _BEFORE_KIND),
            type_coerce(table.c.kind, String).label("kind"),
            *(table.c[name] for name in _BEFORE_ROVER_NAME),
            # one name for everyone: students and observers may list no rovers
            Rover.name.label("rover_name"),
            *(table.c[name] for name in _BEFORE_WINDOWS),
            cast(table.c.windows, Text).label("windows"),
            # both lists from one text, written over it and the NULL beside it
            _class_links().label("class_ids"),
            null().label("observer_class_ids"),
            *(table.c[name] for name in _BEFORE_PARAMS),
            type_coerce(cast(table.c.params, Text), _STORED_JSON).label("params"),
            type_coerce(cast(table.c.objectives, Text), _STORED_JSON).label("objectives"),
            *(page_datetime(table.c[name]) for name in _LAST),
            # how many the actor sees in all, on every row (SQLite counts once a statement):
            # no second statement for a full page. Not a field of the page's rows
            _count_of_missions(role).scalar_subquery().label("total"),
        )
        .outerjoin(Rover, Rover.id == table.c.rover_id)
        # the page's ids first, then its rows: SQLite sorts ids, not whole rows
        .where(table.c.id.in_(_page_ids_of_missions(role).scalar_subquery()))
        .order_by(table.c.id)
    )


_BEFORE_KIND = ("id", "school_id", "created_by_id", "title", "description")
_BEFORE_ROVER_NAME = ("yard_id", "rover_id")
_BEFORE_WINDOWS = ("uplink_delay_s", "downlink_delay_s")
_BEFORE_PARAMS = ("uplink_bandwidth_bps", "downlink_bandwidth_bps", "message_ttl_s")
_LAST = ("template", "created_at", "updated_at")


@cache
def _count_of_missions(role: Role) -> Select[int]:
    return select(func.count()).select_from(visible_mission_ids(role).subquery())


@cache
def _page_ids_of_missions(role: Role) -> Select[int] | CompoundSelect:
    """The ids of the page of missions an actor of `role` sees, in order."""
    return (
        visible_mission_ids(role)
        .order_by(literal_column("id"))
        .offset(bindparam("offset", type_=Integer))
        .limit(bindparam("limit", type_=Integer))
    )


@cache
def _ids_of_missions(role: Role) -> Select[Any]:
    """The ids of `_page_of_missions`' page, in its order, each with the count beside it."""
    page_ids = _page_ids_of_missions(role).subquery()
    total = _count_of_missions(role).scalar_subquery().label("total")
    return select(page_ids.c.id, total).order_by(page_ids.c.id)


async def _count(session: AsyncSession, role: Role, who: dict[str, Any]) -> int:
    """How many missions the actor `who` of `role` sees (for a page past the end)."""
    return int((await read_values(session, _count_of_missions(role), who))[0][0] or 0)


async def visible_mission_ids_page(
    session: AsyncSession, actor: User, *, offset: int, limit: int
) -> tuple[list[int], int]:
    """The ids of `list_missions`' page (the same missions in the same order), and how
    many there are in all: for a caller that has the rows themselves already."""
    who = {ACTOR_ID.key: actor.id, SCHOOL_ID.key: actor.school_id}
    found = await read_values(
        session, _ids_of_missions(actor.role), {**who, "offset": offset, "limit": limit}
    )
    if not found:
        return [], await _count(session, actor.role, who)
    return [row[0] for row in found], int(found[0][1])


async def list_missions(
    session: AsyncSession, actor: User, *, offset: int, limit: int
) -> tuple[list[dict[str, Any]], int]:
    """One page of the missions `actor` sees, as plain rows with the fields of
    `MissionPublic` in its order (the columns of `missions` plus `rover_name`, `class_ids`
    and `observer_class_ids`), and how many there are in all. `kind` is its text, the class
    links are tuples shared by the rows that have the same (read only), `windows` is its
    stored text, and `params` and `objectives` are `orjson.Fragment`s of theirs.

    The busiest list of the API (see bench/api.py), so it reads rows, not ORM objects, in one
    statement: the page, its class links and the count beside it; a second (the count
    alone) only for a page past the end. (A window count in the page's query made SQLite
    sort every row it kept: it cost more than the page.)"""
    who = {ACTOR_ID.key: actor.id, SCHOOL_ID.key: actor.school_id}
    # below the ORM and SQLAlchemy's execution of a statement (see `read_values`)
    bound = {**who, "offset": offset, "limit": limit}
    found = await read_page_rows(session, _page_of_missions(actor.role), bound)
    if not found:  # past the end (or nothing to see): the count alone
        return [], await _count(session, actor.role, who)
    rows = _MISSION_ROWS.items(found)  # (the last column, the count, is past the fields)
    # a page's missions share a few sets of classes (a class's missions): each read once
    links: dict[str | None, Links] = {}
    for row in rows:
        text = row["class_ids"]
        both = links.get(text)
        if both is None:
            both = links[text] = _links(text)
        row["class_ids"], row["observer_class_ids"] = both
    return rows, int(found[0][-1])


Links = tuple[tuple[int, ...], tuple[int, ...]]
# the page's rows as dicts of `MissionPublic`'s fields, which its columns are in order
_MISSION_ROWS = PlainPage(MissionPublic)


def _links(text: str | None) -> Links:
    """(class ids, observer class ids) as `_class_links` writes them, each ascending."""
    if text is None:
        return (), ()
    ids = sorted(map(int, text.split(",")))
    if ids[0] > 0:  # no observer classes, as most missions
        return tuple(ids), ()
    return tuple(i for i in ids if i > 0), tuple(-i for i in reversed(ids) if i < 0)


async def member_links(session: AsyncSession, mission_id: int, user_id: int) -> list[MissionClass]:
    """The mission's class links through which `user_id` takes part."""
    rows = await session.scalars(
        select(MissionClass).where(
            MissionClass.mission_id == mission_id,
            MissionClass.class_id.in_(member_class_ids(user_id)),
        )
    )
    return list(rows)
