"""Administrator's operations run from the command line, outside any HTTP request."""

from __future__ import annotations

from server.accounts import service as accounts
from server.accounts.models import User
from server.accounts.schemas import UserCreate
from server.core.database import Database
from server.core.errors import AppError
from server.core.security import PasswordHasher
from server.core.settings import Settings


def hasher_for(settings: Settings) -> PasswordHasher:
    return PasswordHasher(
        memory_kib=settings.argon2_memory_kib,
        time_cost=settings.argon2_time_cost,
        parallelism=settings.argon2_parallelism,
        concurrency=settings.password_hash_concurrency,
    )


async def create_user(settings: Settings, data: UserCreate) -> User:
    db = Database(settings.resolved_database_url, sqlite_synchronous=settings.sqlite_synchronous)
    try:
        async with db.transaction() as session:
            return await accounts.create_user(session, hasher_for(settings), None, data)
    except AppError as exc:
        raise SystemExit(f"marsyard: {exc.detail}") from exc
    finally:
        await db.dispose()
