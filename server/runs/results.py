"""What a run leaves: its record (for the page, the results and the downloads) and the preview
of a script in the run's yard before it is sent."""

from __future__ import annotations

from typing import Any

from sqlalchemy.ext.asyncio import AsyncSession

from rover_agent.script import ScriptError, parse_script
from rover_agent.script.preview import Pose, first_problem, preview
from server.accounts.models import User
from server.core.errors import Unprocessable
from server.runs import repository
from server.runs.errors import RunRecordTooLarge
from server.runs.record import build_record
from server.runs.schemas import PreviewAnswer, PreviewStart, RunPublic
from server.runs.service import get_run_for
from server.yards.repository import get_yard

# a run's record is read whole: past this many messages the download is refused, not cut
MAX_RECORD_MESSAGES = 200_000


async def run_record(session: AsyncSession, user: User, run_id: int) -> dict[str, Any]:
    """The record of a run the user sees (404 otherwise): see `record.build_record`."""
    run, _access = await get_run_for(session, user, run_id)
    rows = await repository.link_messages_of_run(session, run_id, MAX_RECORD_MESSAGES + 1)
    if len(rows) > MAX_RECORD_MESSAGES:
        raise RunRecordTooLarge(
            f"Run {run_id} has more than {MAX_RECORD_MESSAGES} messages; "
            "read them page by page from /api/runs/{id}/messages"
        )
    public = RunPublic.model_validate(run).model_dump(mode="json")
    return build_record(public, rows)  # the rows carry the columns StoredMessage names


async def preview_script(
    session: AsyncSession, user: User, run_id: int, text: str, start: PreviewStart | None
) -> PreviewAnswer:
    """The expected path of `text` in the run's yard from `start` (default: the yard's start);
    422 with the line and column of each problem if the script does not parse."""
    run, _access = await get_run_for(session, user, run_id)
    try:
        program = parse_script(text)
    except ScriptError as exc:
        raise Unprocessable([issue.to_dict() for issue in exc.issues]) from exc
    yard = await get_yard(session, run.mission.yard_id)
    if yard is None:
        raise Unprocessable("The run's yard no longer exists")
    pose = Pose(start.x, start.y, start.heading_deg) if start is not None else None
    points = preview(program, yard.document, pose)
    problem = first_problem(points)
    return PreviewAnswer.model_validate(
        {
            "points": [point.to_dict() for point in points],
            "duration_s": points[-1].t if points else 0.0,
            "first_problem": problem.to_dict() if problem is not None else None,
        }
    )
