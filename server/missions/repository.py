"""Queries of the missions domain, including who sees which mission."""

from __future__ import annotations

from typing import Any

from sqlalchemy import ColumnElement, Select, func, or_, select, true
from sqlalchemy.ext.asyncio import AsyncSession
from sqlalchemy.orm import selectinload

from server.accounts.models import Role, User
from server.classes.models import ClassMember
from server.classes.repository import member_class_ids
from server.missions.models import Mission, MissionClass


async def get_mission(session: AsyncSession, mission_id: int) -> Mission | None:
    return await session.scalar(
        select(Mission)
        .where(Mission.id == mission_id)
        .options(selectinload(Mission.class_links))
        .execution_options(populate_existing=True)
    )


def linked_mission_ids(user_id: int, *, observer_only: bool) -> Select[int]:
    """Ids of the missions linked to a class `user_id` is a member of (only as observers
    when `observer_only`)."""
    query = select(MissionClass.mission_id).where(
        MissionClass.class_id.in_(member_class_ids(user_id))
    )
    if observer_only:
        query = query.where(MissionClass.observer.is_(True))
    return query


def visible_missions(actor: User) -> ColumnElement[bool]:
    """The condition on `Mission` of the missions `actor` sees (see `service.mission_access`)."""
    linked = Mission.id.in_(linked_mission_ids(actor.id, observer_only=False))
    if actor.role is Role.admin:
        return true()
    if actor.role is Role.teacher:
        return or_(Mission.school_id == actor.school_id, linked)
    return or_(Mission.created_by_id == actor.id, linked)


# the tables list_missions reads (visible_missions included)
LIST_TABLES = frozenset(
    {Mission.__tablename__, MissionClass.__tablename__, ClassMember.__tablename__}
)


async def list_missions(
    session: AsyncSession, actor: User, *, offset: int, limit: int
) -> tuple[list[dict[str, Any]], int]:
    """One page of the missions `actor` sees, as plain rows (the columns of `missions` plus
    `class_ids` and `observer_class_ids`), and how many there are in all.

    The busiest list of the API (see bench/api.py), so it reads rows, not ORM objects, and
    takes the total from a window count in the page's own query: two queries in all."""
    table = Mission.__table__
    condition = visible_missions(actor)
    page = (
        await session.execute(
            select(table, func.count().over().label("total_count"))
            .where(condition)
            .order_by(table.c.id)
            .offset(offset)
            .limit(limit)
        )
    ).mappings()
    rows = [dict(row) for row in page]
    if not rows:
        total = (
            await session.scalar(select(func.count(Mission.id)).where(condition)) if offset else 0
        )
        return [], int(total or 0)
    total = int(rows[0]["total_count"])
    links = await session.execute(
        select(MissionClass.mission_id, MissionClass.class_id, MissionClass.observer)
        .where(MissionClass.mission_id.in_([row["id"] for row in rows]))
        .order_by(MissionClass.class_id)
    )
    by_mission: dict[int, tuple[list[int], list[int]]] = {row["id"]: ([], []) for row in rows}
    for mission_id, class_id, observer in links:
        by_mission[mission_id][1 if observer else 0].append(class_id)
    for row in rows:
        del row["total_count"]
        row["class_ids"], row["observer_class_ids"] = by_mission[row["id"]]
    return rows, total


async def member_links(session: AsyncSession, mission_id: int, user_id: int) -> list[MissionClass]:
    """The mission's class links through which `user_id` takes part."""
    rows = await session.scalars(
        select(MissionClass).where(
            MissionClass.mission_id == mission_id,
            MissionClass.class_id.in_(member_class_ids(user_id)),
        )
    )
    return list(rows)
