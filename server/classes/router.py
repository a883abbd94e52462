"""Classes and their members."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Query, Response, status

from server.accounts.models import User
from server.classes import repository, service
from server.classes.models import ClassMember
from server.classes.schemas import (
    ClassCreate,
    ClassList,
    ClassPublic,
    IdPath,
    MemberAdd,
    MemberList,
    MemberPublic,
    ObservableClass,
    ObservableClassList,
)
from server.core.pagination import PageDep, PlainPage
from server.deps import CurrentTeacher, CurrentUser, SessionDep

router = APIRouter(prefix="/api/classes", tags=["classes"])
# the JSON of `ClassList`, of rows already of their fields' types
_CLASS_PAGE = PlainPage(ClassPublic)
_MEMBER_PAGE = PlainPage(MemberPublic)


def _member(member: ClassMember, user: User) -> MemberPublic:
    return MemberPublic(
        user_id=user.id,
        username=user.username,
        display_name=user.display_name,
        role=user.role,
        added_at=member.added_at,
    )


@router.post("", response_model=ClassPublic, status_code=status.HTTP_201_CREATED)
async def create_class(body: ClassCreate, session: SessionDep, user: CurrentTeacher) -> ClassPublic:
    """A class in the teacher's own school; names are unique in a school (409)."""
    return ClassPublic.model_validate(await service.create_class(session, user, body))


@router.get("", response_model=ClassList)
async def list_classes(session: SessionDep, user: CurrentUser, page: PageDep) -> Response:
    """Teachers: their school's classes; students and observers: the classes they are in."""
    rows, total = await service.list_visible_classes(session, user, page.offset, page.limit)
    return _CLASS_PAGE.response(_CLASS_PAGE.items(rows), total, page)


@router.get("/observable", response_model=ObservableClassList)
async def list_observable_classes(
    session: SessionDep,
    user: CurrentTeacher,
    page: PageDep,
    q: Annotated[str, Query(max_length=100, description="part of a class's or school's name")] = "",
    ids: Annotated[
        list[int] | None,
        Query(alias="id", max_length=100, description="only these classes (to name chosen ones)"),
    ] = None,
) -> ObservableClassList:
    """Teachers and admins: the classes of every school that a mission may have as observer
    classes (read only), each with its school's name, so that they are picked by name."""
    rows, total = await repository.list_observable_classes(
        session, q.strip(), ids, page.offset, page.limit
    )
    items = [
        ObservableClass(id=i, name=name, school_id=school_id, school_name=school)
        for i, name, school_id, school in rows
    ]
    return ObservableClassList(items=items, total=total, offset=page.offset, limit=page.limit)


@router.get("/{class_id}", response_model=ClassPublic)
async def get_class(class_id: IdPath, session: SessionDep, user: CurrentUser) -> ClassPublic:
    return ClassPublic.model_validate(await service.get_visible_class(session, user, class_id))


@router.post(
    "/{class_id}/members", response_model=MemberPublic, status_code=status.HTTP_201_CREATED
)
async def add_member(
    class_id: IdPath, body: MemberAdd, session: SessionDep, user: CurrentUser
) -> MemberPublic:
    """Adds a user of the class's school; 409 if already a member."""
    member, member_user = await service.add_member(session, user, class_id, body)
    return _member(member, member_user)


@router.get("/{class_id}/members", response_model=MemberList)
async def list_members(
    class_id: IdPath, session: SessionDep, user: CurrentUser, page: PageDep
) -> Response:
    items, total = await service.list_members_json(
        session, user, class_id, page.offset, page.limit, _MEMBER_PAGE
    )
    return _MEMBER_PAGE.response(items, total, page)


@router.delete("/{class_id}/members/{user_id}", status_code=status.HTTP_204_NO_CONTENT)
async def remove_member(
    class_id: IdPath, user_id: IdPath, session: SessionDep, user: CurrentUser
) -> None:
    await service.remove_member(session, user, class_id, user_id)
