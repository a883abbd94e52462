"""Rules of the yards domain: who sees which yard; the shipped yards; admins add yards.

A yard with no school is shared by every school (the shipped `mini` and `main` are); a
school's own yard is seen by that school only. Every document is validated by
`localization.yard`, the one reader of the format.
"""

from __future__ import annotations

from typing import Any

from sqlalchemy.exc import IntegrityError
from sqlalchemy.ext.asyncio import AsyncSession

from localization.yard import YardError, load_yard, shipped_yard_names, yard_from_dict
from server.accounts import repository as accounts_repository
from server.accounts.errors import SchoolNotFound
from server.accounts.models import Role, User
from server.core.database import Database
from server.core.errors import Unprocessable
from server.core.pagination import PageRows
from server.yards import repository
from server.yards.errors import YardNameTaken, YardNotFound
from server.yards.models import Yard

# a yard document larger than this is refused (the shipped ones are a few KiB)
MAX_DOCUMENT_CHARS = 1_000_000


def can_see_yard(actor: User, yard: Yard) -> bool:
    return actor.role is Role.admin or yard.school_id in (None, actor.school_id)


async def get_visible_yard(session: AsyncSession, actor: User, yard_id: int) -> Yard:
    yard = await repository.get_yard(session, yard_id)
    if yard is None or not can_see_yard(actor, yard):
        raise YardNotFound()
    return yard


async def list_visible_yards(
    session: AsyncSession, actor: User, offset: int, limit: int
) -> tuple[PageRows, int]:
    """A page of the yards `actor` sees, as rows with the columns of `yards` (the document
    as its stored JSON text, see `repository.list_yards`)."""
    return await repository.list_yards(
        session,
        school_id=actor.school_id,
        everything=actor.role is Role.admin,
        offset=offset,
        limit=limit,
    )


def _yard_error(message: str) -> Unprocessable:
    return Unprocessable([{"loc": ["body"], "msg": message, "type": "yard_error"}])


async def create_yard(
    session: AsyncSession, document: dict[str, Any], school_id: int | None
) -> Yard:
    """Admins only (checked by the handler). `school_id` None: shared by every school."""
    if len(repr(document)) > MAX_DOCUMENT_CHARS:
        raise _yard_error(f"yard document larger than {MAX_DOCUMENT_CHARS} characters")
    try:
        parsed = yard_from_dict(document, "yard")
    except YardError as exc:
        raise _yard_error(str(exc)) from exc
    if school_id is not None and await accounts_repository.get_school(session, school_id) is None:
        raise SchoolNotFound()
    if await repository.get_yard_by_name(session, parsed.name):
        raise YardNameTaken()
    yard = Yard(
        name=parsed.name,
        kind=parsed.kind,
        title=parsed.title,
        school_id=school_id,
        document=parsed.to_dict(),
    )
    session.add(yard)
    try:
        await session.flush()
    except IntegrityError as exc:
        raise YardNameTaken() from exc
    return yard


async def sync_shipped_yards(db: Database) -> None:
    """Inserts the shipped yards that are missing and refreshes changed ones (idempotent).

    Run in the app's lifespan, so a fresh database has `mini` and `main` on first start and
    an upgraded project's shipped maps replace the old ones.
    """
    documents = {name: load_yard(name).to_dict() for name in shipped_yard_names()}
    try:
        async with db.transaction() as session:
            existing = await repository.yards_by_name(session, list(documents))
            for name, document in documents.items():
                yard = existing.get(name)
                if yard is None:
                    session.add(_shipped(name, document))
                elif yard.school_id is None and yard.document != document:
                    yard.kind, yard.title = document["kind"], document["title"]
                    yard.document = document
    except IntegrityError:
        pass  # another process inserted them at the same moment


def _shipped(name: str, document: dict[str, Any]) -> Yard:
    return Yard(
        name=name,
        kind=document["kind"],
        title=document["title"],
        school_id=None,
        document=document,
    )
