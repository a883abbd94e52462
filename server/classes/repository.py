"""Queries of the classes domain."""

from __future__ import annotations

from collections.abc import Collection
from functools import cache
from typing import Any

from sqlalchemy import ColumnElement, Integer, Select, bindparam, func, or_, select
from sqlalchemy.ext.asyncio import AsyncSession

from server.accounts.models import School, User
from server.classes.models import ClassMember, SchoolClass
from server.core.pagination import (
    PageRows,
    count_of,
    enum_as_text,
    fetch_page,
    page_datetime,
    paged,
    read_page,
)
from server.core.unit_of_work import read_values


async def get_class(session: AsyncSession, class_id: int) -> SchoolClass | None:
    return await session.get(SchoolClass, class_id)


async def get_class_by_name(session: AsyncSession, school_id: int, name: str) -> SchoolClass | None:
    return await session.scalar(
        select(SchoolClass).where(SchoolClass.school_id == school_id, SchoolClass.name == name)
    )


async def get_classes(session: AsyncSession, class_ids: Collection[int]) -> list[SchoolClass]:
    if not class_ids:
        return []
    rows = await session.scalars(select(SchoolClass).where(SchoolClass.id.in_(class_ids)))
    return list(rows)


def member_class_ids(user_id: int | ColumnElement[int]) -> Select[int]:
    """A subquery: ids of the classes `user_id` (or a bind parameter) is a member of."""
    return select(ClassMember.class_id).where(ClassMember.user_id == user_id)


# the statements of `list_classes`, built once for each filter and bound at each call
@cache
def _classes(by_school: bool, by_member: bool) -> tuple[Select[*tuple[Any, ...]], Select[int]]:
    query = select(*SchoolClass.__table__.columns)
    if by_school:
        query = query.where(SchoolClass.school_id == bindparam("school_id", type_=Integer))
    if by_member:
        member = bindparam("member_id", type_=Integer)
        query = query.where(SchoolClass.id.in_(member_class_ids(member)))
    return paged(query.order_by(SchoolClass.id)), count_of(query)


async def list_classes(
    session: AsyncSession,
    *,
    school_id: int | None,
    member_id: int | None,
    offset: int,
    limit: int,
) -> tuple[PageRows, int]:
    """A page of classes as rows (the columns of `classes`), those of `school_id` and those
    `member_id` is a member of, if given."""
    page, count = _classes(school_id is not None, member_id is not None)
    params = {"school_id": school_id, "member_id": member_id}
    return await read_page(session, page, count, params, offset=offset, limit=limit)


async def get_membership(session: AsyncSession, class_id: int, user_id: int) -> ClassMember | None:
    return await session.get(ClassMember, (class_id, user_id))


async def is_member(session: AsyncSession, class_id: int, user_id: int) -> bool:
    return await get_membership(session, class_id, user_id) is not None


# built once, bound at each call: a page of a class's members with all the page needs
# beside its rows, in one statement. Each row carries how many members the class has and
# who may see the class (its school and whether the asker is a member): subqueries of
# constants, run once a statement (a window count would sort the whole class again).
_CLASS_ID = bindparam("class_id", type_=Integer)
_ASKER_ID = bindparam("user_id", type_=Integer)
# (every membership has its user: the foreign key cascades a user's deletion)
_MEMBER_COUNT = (
    select(func.count()).select_from(ClassMember).where(ClassMember.class_id == _CLASS_ID)
)
_CLASS_SCHOOL = select(SchoolClass.school_id).where(SchoolClass.id == _CLASS_ID)
_ASKER_IS_MEMBER = (
    select(ClassMember.user_id)
    .where(ClassMember.class_id == _CLASS_ID, ClassMember.user_id == _ASKER_ID)
    .exists()
)


def _members_page(*shown: Any, users: bool) -> Select[Any]:
    """A page of the class's members: `shown` of each (columns of `class_members`, and of
    `users` if `users`), then the facts of the class (the last three columns)."""
    query = select(
        *shown,
        _MEMBER_COUNT.scalar_subquery().label("total"),
        _CLASS_SCHOOL.scalar_subquery().label("class_school_id"),
        _ASKER_IS_MEMBER.label("asker_is_member"),
    )
    if users:
        query = query.join(User, User.id == ClassMember.user_id)
    # the users' ids, in the order of the membership index (no sort of its own)
    return paged(query.where(ClassMember.class_id == _CLASS_ID).order_by(ClassMember.user_id))


_MEMBERS_PAGE = _members_page(
    ClassMember.user_id,
    User.username,
    User.display_name,
    enum_as_text(User.role),
    page_datetime(ClassMember.added_at),
    users=True,
)
# the same of a class whose page is empty (no members, or an offset past the end)
_CLASS_FACTS = select(
    _MEMBER_COUNT.scalar_subquery(), SchoolClass.school_id, _ASKER_IS_MEMBER
).where(SchoolClass.id == _CLASS_ID)


async def list_members(
    session: AsyncSession, class_id: int, asker_id: int, *, offset: int, limit: int
) -> tuple[list[tuple[Any, ...]], int, tuple[int, bool] | None]:
    """A page of the class's members as tuples of (user_id, username, display_name, role,
    added_at, ...), how many there are, and the class's school and whether `asker_id` is
    a member (None: no such class): one statement, two for an empty page."""
    return await _page_and_facts(session, _MEMBERS_PAGE, class_id, asker_id, offset, limit)


# `_MEMBERS_PAGE` with the members' ids alone (for a caller that has their rows already)
_MEMBER_IDS_PAGE = _members_page(ClassMember.user_id, users=False)


async def member_ids(
    session: AsyncSession, class_id: int, asker_id: int, *, offset: int, limit: int
) -> tuple[list[int], int, tuple[int, bool] | None]:
    """`list_members` with the members' user ids alone, in its order."""
    rows, total, facts = await _page_and_facts(
        session, _MEMBER_IDS_PAGE, class_id, asker_id, offset, limit
    )
    return [row[0] for row in rows], total, facts


async def _page_and_facts(
    session: AsyncSession,
    page: Any,
    class_id: int,
    asker_id: int,
    offset: int,
    limit: int,
) -> tuple[list[tuple[Any, ...]], int, tuple[int, bool] | None]:
    params = {"class_id": class_id, "user_id": asker_id, "offset": offset, "limit": limit}
    rows = await read_values(session, page, params)
    if rows:
        total, class_school_id, asker_is_member = rows[0][-3:]  # (the facts: the last three)
        return rows, total, (class_school_id, bool(asker_is_member))
    facts = await read_values(session, _CLASS_FACTS, params)
    if not facts:
        return rows, 0, None
    total, school_id, asker_is_member = facts[0]
    return rows, total, (school_id, bool(asker_is_member))


async def list_observable_classes(
    session: AsyncSession, name_contains: str, ids: list[int] | None, offset: int, limit: int
) -> tuple[list[tuple[int, str, int, str]], int]:
    """Every school's classes whose name (or school's name) contains `name_contains` (any
    case), only `ids` if given, by school and name: rows of (id, name, school_id,
    school_name), and how many match in all."""
    query = select(SchoolClass.id, SchoolClass.name, School.id, School.name).join(
        School, School.id == SchoolClass.school_id
    )
    if name_contains:
        pattern = (
            "%" + name_contains.replace("\\", "\\\\").replace("%", "\\%").replace("_", "\\_") + "%"
        )
        query = query.where(
            or_(
                SchoolClass.name.ilike(pattern, escape="\\"),
                School.name.ilike(pattern, escape="\\"),
            )
        )
    if ids is not None:
        query = query.where(SchoolClass.id.in_(ids))
    ordered = query.order_by(School.name, SchoolClass.name, SchoolClass.id)
    return await fetch_page(session, ordered, offset=offset, limit=limit, scalars=False)
