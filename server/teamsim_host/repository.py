"""Queries of the teamsim host."""

from __future__ import annotations

from typing import Any

from sqlalchemy import select
from sqlalchemy.ext.asyncio import AsyncSession

from server.core.unit_of_work import read_rows
from server.missions.models import Mission, MissionKind
from server.runs.models import IS_ACTIVE, Run

# built once: the host asks on every change of a run (each start and end of any run), and
# the ORM's statement building and execution cost three times the query itself
_ACTIVE_TEAMSIM_RUNS = (
    select(Run.id, Mission.params)
    .join(Mission, Mission.id == Run.mission_id)
    .where(Run.status == IS_ACTIVE, Mission.kind == MissionKind.teamsim)
)


async def active_teamsim_runs(session: AsyncSession) -> dict[int, dict[str, Any]]:
    """Run id -> its mission's params, for every active run of a teamsim mission."""
    rows = await read_rows(session, _ACTIVE_TEAMSIM_RUNS)
    return {run_id: dict(params or {}) for run_id, params in rows}
