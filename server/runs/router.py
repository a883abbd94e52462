"""Runs: start one on a mission, see them, end them, read and download their record, preview
a script in their yard. The link adds /script, /messages, /stop."""

from __future__ import annotations

from typing import Annotated, Any, Literal

from fastapi import APIRouter, Body, Depends, Path, Query, Request, Response, status

from server.classes.schemas import ID_MAX, IdPath, json_response, row_serializer
from server.core.pagination import PageDep, PlainPage
from server.deps import CurrentUser, RuntimeDep, SessionDep
from server.runs import export, results, service
from server.runs.models import RunStatus
from server.runs.pictures import PictureStore
from server.runs.schemas import (
    PreviewAnswer,
    PreviewRequest,
    RunDetail,
    RunList,
    RunPublic,
    RunStart,
)
from server.runtime import runtime_of

router = APIRouter(prefix="/api", tags=["runs"])
# the JSON of `RunList` and `RunDetail`, of rows already of their fields' types
_RUN_PAGE = PlainPage(RunPublic)
_RUN_DETAIL = row_serializer(RunDetail)


def get_picture_store(request: Request) -> PictureStore:
    return runtime_of(request).picture_store


PictureStoreDep = Annotated[PictureStore, Depends(get_picture_store)]


@router.post(
    "/missions/{mission_id}/runs", response_model=RunPublic, status_code=status.HTTP_201_CREATED
)
async def start_run(
    mission_id: IdPath,
    session: SessionDep,
    user: CurrentUser,
    runtime: RuntimeDep,
    body: Annotated[RunStart | None, Body()] = None,
) -> RunPublic:
    """Starts driving the mission's rover; connect to `ws_path` next. 409 if another run
    drives the rover, unless a teacher sends `take_over: true`."""
    take_over = body.take_over if body else False
    run, rover_name = await service.start(
        session, user, mission_id, take_over, started=runtime.hub.run_started
    )
    return service.public_started(run, user, rover_name)


@router.get("/runs", response_model=RunList)
async def list_runs(
    session: SessionDep,
    user: CurrentUser,
    page: PageDep,
    mission_id: Annotated[int | None, Query(ge=1, le=ID_MAX)] = None,
    status: RunStatus | None = None,
) -> Response:
    """The runs the caller sees, newest first: their own, their school's (teachers), those of
    missions they observe."""
    items, total = await service.list_visible_runs(
        session, user, mission_id=mission_id, status=status, offset=page.offset, limit=page.limit
    )
    return _RUN_PAGE.response(items, total, page)


@router.get("/runs/{run_id}", response_model=RunDetail)
async def get_run(run_id: IdPath, session: SessionDep, user: CurrentUser) -> Response:
    """The run with its mission's `yard_id` (read with the run): the console asks for the
    mission and its yard side by side, not one after the other."""
    return json_response(_RUN_DETAIL, await service.run_detail_for(session, user, run_id))


@router.post("/runs/{run_id}/end", response_model=RunPublic)
async def end_run(
    run_id: IdPath, session: SessionDep, user: CurrentUser, runtime: RuntimeDep
) -> RunPublic:
    """The driver or a teacher ends the run; 409 if it has already ended."""
    return await service.end_run(session, user, run_id, ended=runtime.hub.run_ended)


@router.get("/runs/{run_id}/record")
async def get_record(
    run_id: IdPath, session: SessionDep, user: CurrentUser, store: PictureStoreDep
) -> Response:
    """Everything the run's link carried and kept: `run`, `messages` (commands up and events
    down, each with sent, departed, due and delivered times and its decoded `msg`), `events`,
    `path` (the rover's pose at each event), `track` (the recorded odometry and localization,
    thinned; the true pose for teachers), `final_pose`, `captures` and `pictures` (each with
    its `url`). What is still on its way down is not in it yet. The console and the results
    page are drawn from it, so a reload loses nothing."""
    record = await results.run_record(session, user, run_id, store)
    return Response(export.to_json(record), media_type="application/json")


EXPORT_TYPES = {"json": "application/json", "csv": "text/csv", "mcap": "application/octet-stream"}


@router.get("/runs/{run_id}/export")
async def export_record(
    run_id: IdPath,
    session: SessionDep,
    user: CurrentUser,
    store: PictureStoreDep,
    format: Annotated[Literal["json", "csv", "mcap"], Query()] = "json",
) -> Response:
    """The record as a download: `json` (as `/record`), `csv` (one row a message) or `mcap`
    (one JSON channel a topic, with schemas, and the pictures taken on `/marsyard/pictures`
    as foxglove.CompressedImage; opens in Foxglove)."""
    record = await results.run_record(session, user, run_id, store)
    body: bytes | str
    if format == "mcap":
        body = export.to_mcap(record, await results.picture_bytes(record, store))
    elif format == "csv":
        body = export.to_csv(record)
    else:
        body = export.to_json(record)
    return Response(
        body,
        media_type=EXPORT_TYPES[format],
        headers={"Content-Disposition": f'attachment; filename="run-{run_id}.{format}"'},
    )


PictureName = Annotated[str, Path(pattern=r"^[0-9a-f]{16}$", description="a picture's name")]


@router.get("/runs/{run_id}/pictures")
async def list_pictures(
    run_id: IdPath, session: SessionDep, user: CurrentUser, store: PictureStoreDep
) -> dict[str, list[dict[str, Any]]]:
    """The pictures the run's script took that have reached you (`items`, as the record's
    `pictures`): a picture comes down the mission's downlink like any message, held while
    its window is closed. Bounded by the store's pictures per run."""
    return {"items": await results.pictures_of_run(session, user, run_id, store)}


@router.get("/runs/{run_id}/pictures/{name}", response_class=Response)
async def get_picture(
    run_id: IdPath,
    name: PictureName,
    session: SessionDep,
    user: CurrentUser,
    store: PictureStoreDep,
) -> Response:
    """One picture the run's script took (`capture`), the JPEG the rover sent at full
    quality; its name is in the record's `pictures`. 404 before it reaches the viewer."""
    data = await results.picture_of_run(session, user, run_id, name, store)
    return Response(
        data, media_type="image/jpeg", headers={"Cache-Control": "private, max-age=3600"}
    )


@router.post("/runs/{run_id}/script/preview", response_model=PreviewAnswer)
async def preview_script(
    run_id: IdPath, body: PreviewRequest, session: SessionDep, user: CurrentUser
) -> PreviewAnswer:
    """The expected path of a script in the run's yard (no noise, no physics), sampled every
    0.1 m, with the first point that would leave the yard or touch an obstacle; 422 with the
    line and column of each problem if it does not parse. Sends nothing."""
    return await results.preview_script(session, user, run_id, body.text, body.start)
