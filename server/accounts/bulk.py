"""A teacher's class list: many students at once, generated passwords, password resets.

Passwords are generated here (and shown once) so a teacher never has to invent 25 of them;
they avoid letters that read alike on a printed sheet (l/1, O/0).
"""

from __future__ import annotations

import secrets
from typing import Any

from sqlalchemy.ext.asyncio import AsyncSession

from server.accounts import repository
from server.accounts.models import Role, User
from server.accounts.schemas import BulkUserCreate, UserCreate
from server.accounts.service import can_manage_user, create_user, get_visible_user
from server.classes import service as classes
from server.classes.schemas import MemberAdd
from server.core.errors import Forbidden, Unprocessable
from server.core.security import PasswordHasher

PASSWORD_ALPHABET = "abcdefghjkmnpqrstuvwxyz23456789"
PASSWORD_GROUPS = 3  # "kp7m-x3qa-9ftr": 12 characters, about 59 bits
GROUP_LENGTH = 4


def generate_password() -> str:
    groups = (
        "".join(secrets.choice(PASSWORD_ALPHABET) for _ in range(GROUP_LENGTH))
        for _ in range(PASSWORD_GROUPS)
    )
    return "-".join(groups)


def _repeated_usernames(data: BulkUserCreate) -> list[dict[str, Any]]:
    seen: dict[str, int] = {}
    problems = []
    for index, person in enumerate(data.people):
        key = person.username.lower()
        if key in seen:
            problems.append(
                {
                    "loc": ["body", "people", index, "username"],
                    "msg": f"{person.username!r} appears twice (also at {seen[key] + 1})",
                    "type": "value_error",
                }
            )
        seen.setdefault(key, index)
    return problems


async def create_many(
    session: AsyncSession, hasher: PasswordHasher, actor: User, data: BulkUserCreate
) -> list[tuple[User, str]]:
    """Every account of `data` with its generated password, in one unit of work: a taken or
    repeated username refuses the whole list, naming each one, and creates nothing."""
    if actor.role not in (Role.admin, Role.teacher):
        raise Forbidden("Only teachers and admins create accounts")
    problems = _repeated_usernames(data)
    for index, person in enumerate(data.people):
        if await repository.get_user_by_username(session, person.username):
            problems.append(
                {
                    "loc": ["body", "people", index, "username"],
                    "msg": f"{person.username!r} is already taken",
                    "type": "value_error",
                }
            )
    if problems:
        raise Unprocessable(problems)
    if data.class_id is not None:
        # the class is checked before anyone is made (404 outside the actor's school)
        await classes.get_managed_class(session, actor, data.class_id)
    made: list[tuple[User, str]] = []
    for person in data.people:
        password = generate_password()
        user = await create_user(
            session,
            hasher,
            actor,
            UserCreate(
                username=person.username,
                password=password,
                role=data.role,
                display_name=person.display_name,
                school_id=data.school_id,
            ),
        )
        made.append((user, password))
    if data.class_id is not None:
        for user, _password in made:
            await classes.add_member(session, actor, data.class_id, MemberAdd(user_id=user.id))
    return made


async def reset_password(
    session: AsyncSession, hasher: PasswordHasher, actor: User, user_id: int
) -> tuple[User, str]:
    """A new generated password; the user's sessions and tokens stop working."""
    user = await get_visible_user(session, actor, user_id)
    if not can_manage_user(actor, user) or user.id == actor.id:
        raise Forbidden("You may not reset this user's password")
    password = generate_password()
    user.password_hash = await hasher.hash(password)
    user.auth_version += 1
    await session.flush()
    return user, password
