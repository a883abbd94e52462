"""Objectives and results: a run's verdicts, the shipped templates, a class's results table."""

from __future__ import annotations

from typing import Literal

from fastapi import APIRouter, Response

from server.classes.schemas import IdPath
from server.deps import CurrentUser, SessionDep
from server.objectives import service
from server.objectives.schemas import ClassResults, RunObjectives, TemplateList

router = APIRouter(prefix="/api", tags=["objectives"])


@router.get("/mission-templates", response_model=TemplateList)
async def list_templates(user: CurrentUser) -> TemplateList:
    """The ten shipped missions; `POST /api/missions {"template": slug, ...}` makes one."""
    return service.list_templates()


@router.get("/runs/{run_id}/objectives", response_model=RunObjectives)
async def run_objectives(run_id: IdPath, session: SessionDep, user: CurrentUser) -> RunObjectives:
    """Each objective in order: `pending`, `met` (when, and the evidence) or `failed` (why).
    An ended run has every objective decided. Whoever sees the run sees its verdicts."""
    return await service.run_objectives(session, user, run_id)


@router.get(
    "/classes/{class_id}/results",
    response_model=ClassResults,
    responses={200: {"content": {"text/csv": {}}}},
)
async def class_results(
    class_id: IdPath,
    session: SessionDep,
    user: CurrentUser,
    format: Literal["json", "csv"] = "json",
) -> ClassResults | Response:
    """One row per student and mission (best attempt, attempts, time, scripts). Teachers of
    the school see every student; a student sees their own rows. `?format=csv` for a sheet."""
    results = await service.class_results(session, user, class_id)
    if format == "csv":
        return Response(
            service.results_csv(results),
            media_type="text/csv; charset=utf-8",
            headers={"Content-Disposition": f'attachment; filename="class-{class_id}-results.csv"'},
        )
    return results
