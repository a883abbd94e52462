"""Rules of the classes domain.

Teachers manage the classes of their school, admins every class; students and observers see
the classes they are members of. Members are users of the class's school.
"""

from __future__ import annotations

from collections.abc import Hashable, Sequence
from typing import Any

import orjson
from sqlalchemy.exc import IntegrityError
from sqlalchemy.ext.asyncio import AsyncSession

from server.accounts import repository as accounts_repository
from server.accounts.errors import UserNotFound
from server.accounts.models import Role, User
from server.accounts.service import can_see_user
from server.classes import repository
from server.classes.errors import AlreadyMember, ClassNameTaken, ClassNotFound, NotAMember
from server.classes.models import ClassMember, SchoolClass
from server.classes.schemas import ClassCreate, MemberAdd
from server.core.change_counters import MEMBERS
from server.core.errors import Forbidden, Unprocessable
from server.core.pagination import PageRows, PlainPage
from server.core.read_cache import page_of_kept_json


def can_manage_class(actor: User, school_class: SchoolClass) -> bool:
    return _manages_school_class(actor, school_class.school_id)


def _manages_school_class(actor: User, school_id: int) -> bool:
    if actor.role is Role.admin:
        return True
    return actor.role is Role.teacher and actor.school_id == school_id


async def can_see_class(session: AsyncSession, actor: User, school_class: SchoolClass) -> bool:
    if can_manage_class(actor, school_class):
        return True
    return await repository.is_member(session, school_class.id, actor.id)


async def create_class(session: AsyncSession, actor: User, data: ClassCreate) -> SchoolClass:
    if actor.role not in (Role.teacher, Role.admin):
        raise Forbidden("Teachers and admins only")
    if await repository.get_class_by_name(session, actor.school_id, data.name):
        raise ClassNameTaken()
    school_class = SchoolClass(school_id=actor.school_id, name=data.name, created_by_id=actor.id)
    session.add(school_class)
    try:
        await session.flush()
    except IntegrityError as exc:  # a concurrent create of the same name
        raise ClassNameTaken() from exc
    return school_class


async def get_visible_class(session: AsyncSession, actor: User, class_id: int) -> SchoolClass:
    school_class = await repository.get_class(session, class_id)
    if school_class is None or not await can_see_class(session, actor, school_class):
        raise ClassNotFound()
    return school_class


async def get_managed_class(session: AsyncSession, actor: User, class_id: int) -> SchoolClass:
    """A class the actor may change: 404 if invisible, 403 if only visible."""
    school_class = await get_visible_class(session, actor, class_id)
    if not can_manage_class(actor, school_class):
        raise Forbidden("Only a teacher of this school may change this class")
    return school_class


async def list_visible_classes(
    session: AsyncSession, actor: User, offset: int, limit: int
) -> tuple[PageRows, int]:
    """A page of the classes `actor` sees, as rows with the columns of `classes`."""
    if actor.role is Role.admin:
        return await repository.list_classes(
            session, school_id=None, member_id=None, offset=offset, limit=limit
        )
    if actor.role is Role.teacher:
        return await repository.list_classes(
            session, school_id=actor.school_id, member_id=None, offset=offset, limit=limit
        )
    return await repository.list_classes(
        session, school_id=None, member_id=actor.id, offset=offset, limit=limit
    )


async def add_member(
    session: AsyncSession, actor: User, class_id: int, data: MemberAdd
) -> tuple[ClassMember, User]:
    school_class = await get_managed_class(session, actor, class_id)
    user = await accounts_repository.get_user(session, data.user_id)
    if user is None or not can_see_user(actor, user):
        raise UserNotFound()
    if user.school_id != school_class.school_id:
        raise Unprocessable(
            [
                {
                    "loc": ["body", "user_id"],
                    "msg": "the user is not of this class's school",
                    "type": "value_error",
                }
            ]
        )
    if await repository.is_member(session, class_id, user.id):
        raise AlreadyMember()
    member = ClassMember(class_id=class_id, user_id=user.id)
    session.add(member)
    try:
        await session.flush()
    except IntegrityError as exc:
        raise AlreadyMember() from exc
    return member, user


async def remove_member(session: AsyncSession, actor: User, class_id: int, user_id: int) -> None:
    await get_managed_class(session, actor, class_id)
    member = await repository.get_membership(session, class_id, user_id)
    if member is None:
        raise NotAMember()
    await session.delete(member)
    await session.flush()


async def list_members(
    session: AsyncSession, actor: User, class_id: int, offset: int, limit: int
) -> tuple[list[dict[str, Any]], int]:
    """A page of the class's members as the API shows them (the fields of `MemberPublic`,
    in order), if `actor` may see the class (NotFound as `get_visible_class`)."""
    # who may see the class, read with the page: a busy list. The rows of a class the actor
    # may not see are read, and dropped unseen.
    rows, total, found = await repository.list_members(
        session, class_id, actor.id, offset=offset, limit=limit
    )
    _check_sees_class(actor, found)
    # unpacked once, not read by name (each name is a lookup on the row), the row's three
    # facts of the class into names of their own (`*_` would make a list of them a row)
    return [
        {
            "user_id": user_id,
            "username": username,
            "display_name": display_name,
            "role": role,
            "added_at": added_at,
        }
        for user_id, username, display_name, role, added_at, _total, _school, _asker in rows
    ], total


async def list_members_json(
    session: AsyncSession, actor: User, class_id: int, offset: int, limit: int, page: PlainPage
) -> tuple[list[orjson.Fragment], int]:
    """`list_members`' items as `page` writes each (`PlainPage.item_json`), and the total.
    A member shows the same to everyone who sees the class, so their JSON is kept in the
    database's cache (`server.core.read_cache`, while the `members` counter holds): a page
    is who may see the class and its members' ids, read as every time, and the JSON kept
    of them."""

    async def read_ids() -> tuple[Sequence[Hashable], int]:
        ids, total, found = await repository.member_ids(
            session, class_id, actor.id, offset=offset, limit=limit
        )
        _check_sees_class(actor, found)
        return [(class_id, user_id) for user_id in ids], total

    async def read_items() -> tuple[list[dict[str, Any]], int]:
        return await list_members(session, actor, class_id, offset, limit)

    def key_of(item: dict[str, Any]) -> Hashable:
        return (class_id, item["user_id"])

    return await page_of_kept_json(session, MEMBERS, read_ids, read_items, key_of, page.item_json)


def _check_sees_class(actor: User, found: tuple[int, bool] | None) -> None:
    """`found`: the class's school and whether `actor` is a member (None: no such class)."""
    if found is None or not (_manages_school_class(actor, found[0]) or found[1]):
        raise ClassNotFound()
