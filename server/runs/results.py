"""What a run leaves: its record (for the page, the results and the downloads) and the preview
of a script in the run's yard before it is sent."""

from __future__ import annotations

import asyncio
import datetime as dt
import math
import time
from typing import Any

from sqlalchemy.ext.asyncio import AsyncSession

from rover_agent.script import ScriptError, parse_script
from rover_agent.script.preview import Pose, first_problem, preview
from server.accounts.models import User
from server.core.errors import Unprocessable
from server.link.delayline import Intervals, Periodic, Window, window_from_json
from server.runs import repository
from server.runs.errors import PictureNotFound, RunRecordTooLarge
from server.runs.models import Run
from server.runs.pictures import Picture, PictureStore
from server.runs.record import build_record, thinned
from server.runs.schemas import PreviewAnswer, PreviewStart
from server.runs.service import RunAccess, get_run_for, public_run
from server.yards.repository import get_yard

# a run's record is read whole: past this many messages the download is refused, not cut
MAX_RECORD_MESSAGES = 200_000
# the recorded pose telemetry a record carries, per source (thinned evenly past this)
MAX_TRACK_POINTS = 3_000
# which of the pose recorder's sources a record names, and as what
TRACK_SOURCES = {"odom": "odom", "estimate": "estimate", "truth": "truth"}


def sent_by_now(window: Window, run_start: float, delay_s: float, now: float) -> float:
    """The latest send time [s, epoch] of a downlink message that has arrived by `now`.

    A message sent at t departs at the window's first open instant at or after t and arrives
    one delay later (`server.link.delayline.plan`), so it has arrived iff the window was open
    at some instant in [t, now - delay]: the cutoff is the last such open instant. A window
    that has not opened yet gives -inf (nothing has come down)."""
    latest = now - delay_s - run_start  # seconds from the run's start, as windows are
    if isinstance(window, Periodic):
        if latest < window.offset_s:
            return -math.inf
        phase = (latest - window.offset_s) % window.period_s
        open_until = latest if phase < window.open_s else latest - phase + window.open_s
        return run_start + open_until
    if isinstance(window, Intervals):
        cutoff = -math.inf
        for start, end in window.spans:
            if start > latest:
                break
            cutoff = min(latest, end)
        return run_start + cutoff
    return run_start + latest


def _down_line(run: Run) -> tuple[Window, float]:
    """The run's downlink window and one-way delay [s], from its mission."""
    mission = run.mission
    window = window_from_json((mission.windows or {}).get("down"))
    return window, float(mission.downlink_delay_s or 0.0)


def _arrival_cutoff(run: Run, access: RunAccess, transmission_s: float = 0.0) -> float:
    """Downlink sent up to this time [s, epoch] has reached the viewer: a driver or an observer
    sees the rover through the mission's downlink (held while its window is closed, then one
    delay late), a teacher as it is. `transmission_s`: the time the message itself takes to
    send at the line's bandwidth."""
    now = time.time()
    if access is RunAccess.teacher:
        return now
    window, delay_s = _down_line(run)
    # never before the epoch: the cutoff is also a bound in a query
    return max(0.0, sent_by_now(window, run.started_at.timestamp(), delay_s + transmission_s, now))


async def recorded_track(
    session: AsyncSession, run: Run, access: RunAccess
) -> dict[str, list[list[float]]]:
    """The run's recorded poses by source: [[t, x, y, theta, sigma_xy, sigma_theta], ...];
    the true pose only for teachers."""
    sources = [s for s in TRACK_SOURCES if s != "truth" or access is RunAccess.teacher]
    rows = await repository.run_poses(session, run.id, sources, _arrival_cutoff(run, access))
    track: dict[str, list[list[float]]] = {}
    for source, *values in rows:
        track.setdefault(TRACK_SOURCES[source], []).append([round(float(v), 4) for v in values])
    return {source: thinned(points, MAX_TRACK_POINTS) for source, points in track.items()}


async def run_pictures(store: PictureStore | None, run: Run, access: RunAccess) -> list[Picture]:
    """The pictures of the run that have reached the viewer: for all but teachers, a picture
    comes down as any downlink message does (held while the window is closed, then one delay
    and its own transmission time late)."""
    if store is None:
        return []
    kept = await asyncio.to_thread(store.pictures, run.id)
    if access is RunAccess.teacher:
        return kept
    bandwidth = run.mission.downlink_bandwidth_bps
    sending = (lambda size: size * 8.0 / bandwidth) if bandwidth else (lambda _size: 0.0)
    return [p for p in kept if p.received <= _arrival_cutoff(run, access, sending(p.size_bytes))]


async def run_record(
    session: AsyncSession, user: User, run_id: int, store: PictureStore | None = None
) -> dict[str, Any]:
    """The record of a run the user sees (404 otherwise): see `record.build_record`."""
    run, access = await get_run_for(session, user, run_id)
    rows = await repository.link_messages_of_run(session, run_id, MAX_RECORD_MESSAGES + 1)
    if len(rows) > MAX_RECORD_MESSAGES:
        raise RunRecordTooLarge(
            f"Run {run_id} has more than {MAX_RECORD_MESSAGES} messages; "
            "read them page by page from /api/runs/{id}/messages"
        )
    public = (await public_run(session, run)).model_dump(mode="json")
    track = await recorded_track(session, run, access)
    pictures = [p.to_dict() for p in await run_pictures(store, run, access)]
    # the rows carry the columns StoredMessage names
    return build_record(public, rows, now=dt.datetime.now(dt.UTC), track=track, pictures=pictures)


async def pictures_of_run(
    session: AsyncSession, user: User, run_id: int, store: PictureStore | None
) -> list[dict[str, Any]]:
    """The run's pictures that have reached the user, in the order they came (404 if the user
    may not see the run): what the console shows as each capture event comes down."""
    run, access = await get_run_for(session, user, run_id)
    return [p.to_dict() for p in await run_pictures(store, run, access)]


async def picture_of_run(
    session: AsyncSession, user: User, run_id: int, name: str, store: PictureStore | None
) -> bytes:
    """The JPEG of one of the run's pictures the user may see; 404 otherwise."""
    run, access = await get_run_for(session, user, run_id)
    shown = {p.name for p in await run_pictures(store, run, access)}
    data = store.read(run_id, name) if store is not None and name in shown else None
    if data is None:
        raise PictureNotFound()
    return data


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


async def picture_bytes(
    record: dict[str, Any], store: PictureStore | None
) -> list[tuple[dict[str, Any], bytes]]:
    """The record's pictures with their JPEGs (for the MCAP download)."""
    if store is None:
        return []
    run_id = int(record["run"]["id"])
    found = []
    for picture in record.get("pictures", []):
        data = await asyncio.to_thread(store.read, run_id, picture["name"])
        if data is not None:
            found.append((picture, data))
    return found
