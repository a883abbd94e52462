"""Where a fixed yard camera's pictures go: every active run in its yard, of its school.

A fixed camera is a rover connection (`marsyard-rover --backend none --camera sim`) that drives
no run of its own; a camera topic it publishes whose name is one of its yard's cameras (the
yard document's "cameras") is sent down the delay line of each active run of a mission in that
yard and school, so each viewer sees it through their own run's delay. The routes are read
from the database once per rover, then again after `forget_all` (the hub calls it when a run,
mission, rover or yard changes) or once they are older than `max_age_s`.
"""

from __future__ import annotations

import re
import time
from dataclasses import dataclass

from sqlalchemy import select

from server.core.database import Database
from server.missions.models import Mission
from server.rovers.models import Rover
from server.runs.models import IS_ACTIVE, Run
from server.yards.models import Yard

CAMERA_TOPIC = re.compile(r"^/camera/([A-Za-z0-9_-]{1,64})/image/compressed$")


@dataclass(frozen=True)
class _Routes:
    cameras: frozenset[str]
    run_ids: tuple[int, ...]
    read_at: float


class YardCameraRoutes:
    def __init__(self, db: Database, max_age_s: float = 2.0) -> None:
        self.db, self.max_age_s = db, max_age_s
        self._routes: dict[int, _Routes] = {}

    def forget(self, rover_id: int) -> None:
        self._routes.pop(rover_id, None)

    def forget_all(self) -> None:
        self._routes.clear()

    async def runs_for(self, rover_id: int, topic: str) -> tuple[int, ...]:
        """The runs that see this rover's `topic` as a yard camera's (none if it is not one)."""
        match = CAMERA_TOPIC.match(topic)
        if match is None:
            return ()
        routes = self._routes.get(rover_id)
        now = time.monotonic()
        if routes is None or now - routes.read_at > self.max_age_s:
            routes = self._routes[rover_id] = await self._read(rover_id, now)
        return routes.run_ids if match.group(1) in routes.cameras else ()

    async def _read(self, rover_id: int, now: float) -> _Routes:
        async with self.db.transaction() as session:
            row = (
                await session.execute(
                    select(Rover.yard_id, Rover.school_id, Yard.document)
                    .join(Yard, Yard.id == Rover.yard_id)
                    .where(Rover.id == rover_id)
                )
            ).first()
            if row is None:
                return _Routes(frozenset(), (), now)
            yard_id, school_id, document = row
            # as on their topics: a ROS name holds no '-' (rover_agent.msgs.camera_topic)
            cameras = frozenset(
                str(c.get("name")).replace("-", "_")
                for c in (document or {}).get("cameras", [])
                if isinstance(c, dict)
            )
            run_ids = await session.scalars(
                select(Run.id)
                .join(Mission, Mission.id == Run.mission_id)
                .where(
                    Mission.yard_id == yard_id,
                    Mission.school_id == school_id,
                    Run.status == IS_ACTIVE,
                )
                .order_by(Run.id)
            )
            return _Routes(cameras, tuple(int(i) for i in run_ids), now)
