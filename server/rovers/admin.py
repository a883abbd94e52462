"""`marsyard rover register`: the administrator's rover registration, outside any request."""

from __future__ import annotations

from pydantic import ValidationError

from server.core.database import Database
from server.core.errors import AppError
from server.core.settings import Settings
from server.rovers import service
from server.rovers.models import Rover
from server.rovers.schemas import RoverCreate
from server.yards import repository as yards_repository
from server.yards.service import sync_shipped_yards


async def register_rover(
    settings: Settings, name: str, yard: str, school_id: int | None = None
) -> tuple[Rover, str]:
    """Registers rover `name` in `yard` (a yard name or id); returns it and its raw token.

    The shipped yards are synced first, so this works on a database no server has opened yet.
    Errors exit with a one-line message naming what is wrong.
    """
    db = Database(settings.resolved_database_url, sqlite_synchronous=settings.sqlite_synchronous)
    try:
        await sync_shipped_yards(db)
        async with db.transaction() as session:
            found = await yards_repository.get_yard_by_name(session, yard)
            if found is None and yard.isdigit():
                found = await yards_repository.get_yard(session, int(yard))
            if found is None:
                known = ", ".join(await yards_repository.yard_names(session))
                raise SystemExit(f"marsyard: no yard {yard!r} (yards: {known})")
            try:
                data = RoverCreate(name=name, yard_id=found.id)
            except ValidationError as exc:
                problems = "; ".join(e["msg"] for e in exc.errors())
                raise SystemExit(f"marsyard: rover name {name!r}: {problems}") from exc
            return await service.register_rover(session, None, data, school_id=school_id)
    except AppError as exc:
        detail = exc.detail
        if isinstance(detail, list):  # field errors: [{"loc", "msg", ...}]
            detail = "; ".join(str(item.get("msg", item)) for item in detail)
        raise SystemExit(f"marsyard: {detail}") from exc
    finally:
        await db.dispose()
