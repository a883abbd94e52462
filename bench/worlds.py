"""The data a benchmark's server starts on: a migrated data folder with one yard and one class,
students in it, and a run per rover on a mission of its own.

Shared by bench/link.py, bench/rover.py and bench/abuse.py, which each need students driving
their own runs and differ only in how many and with what delays.
"""

from __future__ import annotations

import asyncio
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any


def bench_settings(data_dir: Path) -> Any:
    """Test-mode settings with cheap password hashing (the benchmarks log nobody in)."""
    from server.core.settings import Settings

    return Settings(environment="test", data_dir=data_dir, argon2_memory_kib=64, argon2_time_cost=1)


@dataclass
class Seeder:
    """Adds students and runs inside one transaction; see `seeding`."""

    settings: Any
    session: Any
    yard_id: int
    class_id: int

    async def student(self, username: str) -> tuple[Any, str]:
        """A student in the class, and an API token of theirs."""
        from server.accounts.models import Role
        from server.accounts.schemas import UserCreate
        from server.accounts.service import create_user, issue_api_token
        from server.admin import hasher_for
        from server.classes.models import ClassMember

        user = await create_user(
            self.session,
            hasher_for(self.settings),
            None,
            UserCreate(username=username, password="x" * 12, role=Role.student),
        )
        self.session.add(ClassMember(class_id=self.class_id, user_id=user.id))
        return user, await issue_api_token(self.session, self.settings, user)

    async def run(self, rover_name: str, student: Any, up: float = 0.0, down: float = 0.0) -> dict:
        """A rover, a teleop mission for the class with these delays, and `student`'s run on it:
        {"run": id, "rover_token": raw token}."""
        from server.core.security import new_token, token_digest
        from server.missions.models import Mission, MissionClass, MissionKind
        from server.rovers.models import Rover
        from server.runs.models import Run

        raw = new_token()
        rover = Rover(
            name=rover_name, yard_id=self.yard_id, school_id=1, token_hash=token_digest(raw)
        )
        self.session.add(rover)
        await self.session.flush()
        mission = Mission(
            school_id=1, title=rover_name, kind=MissionKind.teleop, yard_id=self.yard_id,
            rover_id=rover.id, uplink_delay_s=up, downlink_delay_s=down, params={},
        )  # fmt: skip
        self.session.add(mission)
        await self.session.flush()
        self.session.add(
            MissionClass(mission_id=mission.id, class_id=self.class_id, observer=False)
        )
        run = Run(mission_id=mission.id, rover_id=rover.id, user_id=student.id)
        self.session.add(run)
        await self.session.flush()
        return {"run": run.id, "rover_token": raw}


@asynccontextmanager
async def seeding(data_dir: Path, name: str = "bench") -> AsyncIterator[Seeder]:
    """Migrate `data_dir`'s database, then seed a yard and a class named `name` in one
    transaction."""
    from server.classes.models import SchoolClass
    from server.core.database import Database
    from server.core.files import private_data_dir
    from server.core.migrate import upgrade_to_head
    from server.yards.models import Yard

    settings = bench_settings(data_dir)
    private_data_dir(settings)
    await asyncio.to_thread(upgrade_to_head, settings.resolved_database_url)
    db = Database(settings.resolved_database_url)
    try:
        async with db.transaction() as session:
            yard = Yard(name=f"{name}-yard", kind="virtual", title=name.title(), document={})
            klass = SchoolClass(school_id=1, name=name)
            session.add_all([yard, klass])
            await session.flush()
            yield Seeder(settings, session, yard.id, klass.id)
    finally:
        await db.dispose()
