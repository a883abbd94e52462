"""Queries of the teamsim host."""

from __future__ import annotations

from typing import Any

from sqlalchemy import select
from sqlalchemy.ext.asyncio import AsyncSession

from server.missions.models import Mission, MissionKind
from server.runs.models import Run, RunStatus


async def active_teamsim_runs(session: AsyncSession) -> dict[int, dict[str, Any]]:
    """Run id -> its mission's params, for every active run of a teamsim mission."""
    rows = await session.execute(
        select(Run.id, Mission.params)
        .join(Mission, Mission.id == Run.mission_id)
        .where(Run.status == RunStatus.active, Mission.kind == MissionKind.teamsim)
    )
    return {run_id: dict(params or {}) for run_id, params in rows.all()}
