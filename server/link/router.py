"""The link's endpoints: the rosbridge websockets and the REST side of the delay lines."""

from __future__ import annotations

from collections.abc import Callable
from typing import Annotated

from fastapi import APIRouter, Depends, Query, Request, Response, WebSocket, status

from server.core.pagination import PageDep, PlainPage
from server.core.params import EntityId
from server.core.security import token_digest
from server.deps import CurrentUser, SessionDep
from server.link import service
from server.link.hub import Hub
from server.link.rover import RoverConnection
from server.link.schemas import (
    LinkMessageList,
    LinkMessagePublic,
    QueuedMessage,
    ScriptSubmit,
    StopRequest,
)
from server.link.sockets import (
    POLICY_VIOLATION,
    TRY_AGAIN_LATER,
    FloodBanned,
    bearer,
    frame_sender,
    may_see_undelayed,
    pump,
    reject,
    resolve_viewer,
    still_allowed_viewer,
    viewer_credential,
)
from server.link.topics import Direction
from server.link.viewer import ViewerConnection
from server.rovers.service import authenticate_rover
from server.runtime import Runtime, runtime_of

router = APIRouter(tags=["link"])
_MESSAGE_PAGE = PlainPage(LinkMessagePublic)


async def get_hub(request: Request) -> Hub:
    return runtime_of(request).hub


HubDep = Annotated[Hub, Depends(get_hub)]


@router.websocket("/ws/runs/{run_id}")
async def run_socket(websocket: WebSocket, run_id: int, undelayed: bool = False) -> None:
    """A run's rover as a rosbridge v2 server, seen through the run's delay lines.

    Authentication: a bearer token (`?token=` or `Authorization: Bearer`), or the session
    cookie from an Origin in `settings.origins` (or the page's own origin, matching Host).
    Access is `get_run_for`'s: observers may only subscribe; the driver and teachers may
    publish the up topics (`/cmd_vel`, `/marsyard/script`) and call the rover's services.
    `?undelayed=true` (teachers and admins only) shows the rover's topics as they leave it,
    without the downlink delay.

    Subscriptions take rosbridge's `compression`: `none` (JSON text), `cbor` and `cbor-raw`
    (binary frames, ROS 1 serialized messages); rosapi (`/rosapi/topics_and_raw_types`, ...)
    answers with the run's real topics and full definitions, so Foxglove and Lichtblick open
    a run by this URL.

    Limits: frames at most `link_browser_max_bytes` (64 KiB); commands at most
    `link_commands_per_s` (burst `link_command_burst`) per socket, `link_user_commands_per_s`
    per person over all sockets and `link_run_commands_per_s` per run, at most
    `link_user_stored_bytes_per_s` bytes of them stored a second per person, and at most
    `link_user_bytes_in_flight` / `link_run_bytes_in_flight` of them stored and not yet
    delivered; more are refused with a status error. A flood closes every socket of its
    person (1008) and keeps them out for `link_flood_ban_s`. At most `link_user_sockets` sockets per
    person and `link_run_sockets` per run (more are closed with 1013); the outgoing queue
    at most `link_outbox_max_bytes`;
    ping every 20 s, closed after 20 s without a pong; per-message deflate off. Slow client:
    telemetry and pictures newest-wins per topic (`link_thin_queue` or the subscription's
    `queue_length`), commands, events and replies never dropped (past `link_reliable_queue`
    queued, closed with 1013). Closed with 1008 within a second of logout, a role change or a
    change to the run's mission that takes the viewer's access away, and within
    `link_recheck_s` of losing access otherwise. Problems are answered with a `status` frame
    carrying the frame's id, after `set_level`.
    """
    runtime = runtime_of(websocket)
    hub, settings, db = runtime.hub, runtime.settings, runtime.db
    credential = viewer_credential(websocket, settings)
    if not 1 <= run_id < 2**31:
        credential = "not found"
    if isinstance(credential, str):
        await reject(websocket, credential)
        return
    flood_key = f"credential:{token_digest(credential.raw)}"
    if hub.banned_for(flood_key) > 0:  # before the database is asked who this is
        await hub.hold_back(flood_key)
        await reject(websocket, "flooding: connect again later")
        return
    try:
        user, access = await resolve_viewer(
            db, settings, credential, run_id, banned_for=hub.banned_for
        )
    except FloodBanned as banned:  # (a fresh token of a person kept out for flooding)
        await hub.hold_back(banned.key)
        await websocket.accept()
        wait = max(hub.banned_for(banned.key), 1.0)
        await websocket.close(POLICY_VIOLATION, f"flooding: connect again in {wait:.0f} s")
        return
    except Exception:
        await reject(websocket, "not found or not allowed")
        return
    if undelayed and not may_see_undelayed(user, access):
        await reject(websocket, "only teachers may watch undelayed")
        return
    # the person's sockets are counted before the run is read: one past the limit (the
    # ninth and tenth of a ten-socket flood) costs no read of the run
    wait = hub.banned_for(f"user:{user.id}")
    refused = (
        f"flooding: connect again in {wait:.0f} s"
        if wait > 0
        else hub.quotas.open_socket(user.id, run_id)
    )
    if refused is not None:
        await websocket.accept()
        await websocket.close(POLICY_VIOLATION if wait > 0 else TRY_AGAIN_LATER, refused)
        return
    try:
        link = await hub.ensure_run(run_id, refresh=True)
        await websocket.accept()
        conn = ViewerConnection(
            hub,
            frame_sender(websocket),
            link=link,
            user_id=user.id,
            access=access,
            undelayed=undelayed,
        )
        conn.flood_keys.append(flood_key)
        await pump(
            websocket,
            conn,
            still_allowed=still_allowed_viewer(db, settings, credential, run_id, user),
            recheck_s=settings.link_recheck_s,
            subscribe_revocations=lambda callback: _follow_access(
                runtime, user.id, hub.mission_of(run_id), callback
            ),
        )
    finally:
        hub.quotas.close_socket(user.id, run_id)


def _follow_access(
    runtime: Runtime, user_id: int, mission_id: int | None, callback: Callable[[], None]
) -> Callable[[], None]:
    """Calls `callback` when a viewer's access may have changed: their credentials (logout,
    role), or the run's mission (the classes that may drive or watch it). Returns the
    function that stops."""
    stops = [runtime.revocations.subscribe(user_id, callback)]
    if mission_id is not None:
        stops.append(runtime.row_followers.follow("missions", mission_id, callback))

    def stop() -> None:
        for each in stops:
            each()

    return stop


@router.websocket("/ws/rover")
async def rover_socket(websocket: WebSocket) -> None:
    """A rover daemon's link: its token (`Authorization: Bearer` or `?token=`) opens this
    endpoint only, and only as that rover.

    The rover advertises and publishes its down topics (`/odom`, `/localization/pose`,
    `/camera/NAME/image/compressed`, `/marsyard/events`, `/marsyard/status`) into the downlink
    of its active run, subscribes to its commands (`/cmd_vel`, `/marsyard/script`; the
    emergency stop `/marsyard/estop` always reaches it) and advertises its services. Each
    delivered command carries its line id (`"id"`); the rover executes an id at most once.

    Limits: frames at most `link_rover_max_bytes`, at most `link_rover_frames_per_s` (burst
    `link_rover_frame_burst`) and stored events at most `link_rover_events_per_s` (burst
    `link_rover_event_burst`) and `link_rover_event_bytes_per_s` bytes a second, counted per
    rover across its connections, more refused with a status error; a sustained flood is closed
    with 1008 and kept out for `link_flood_ban_s`; ping every 20 s, closed after 20 s without
    a pong; per-message deflate off; commands to the rover are never dropped (past
    `link_reliable_queue` queued, closed with 1013, and what was not sent waits in the table);
    a newer connection of the same rover replaces this one (closed with 4000). Closed with 1008
    at once when the rover is deleted or its token rotated through the server, and within
    `link_recheck_s` when that is done behind its back.
    """
    runtime = runtime_of(websocket)
    hub = runtime.hub
    token = bearer(websocket)
    if token is None:
        await reject(websocket, "not authenticated")
        return
    flood_key = f"credential:{token_digest(token)}"
    if hub.banned_for(flood_key) > 0:  # before the database is asked who this is
        await hub.hold_back(flood_key)
        await reject(websocket, "flooding: connect again later")
        return
    try:
        async with runtime.db.transaction() as session:
            rover = await authenticate_rover(session, token)
    except Exception:
        await reject(websocket, "not authenticated")
        return
    rover_id = rover.id
    await websocket.accept()
    wait = hub.banned_for(f"rover:{rover_id}")
    if wait > 0:
        await websocket.close(POLICY_VIOLATION, f"flooding: connect again in {wait:.0f} s")
        return
    conn = RoverConnection(hub, frame_sender(websocket), rover_id=rover_id)
    conn.flood_keys.append(flood_key)
    conn.open()
    run_id = await hub.active_run_of_rover(rover_id, max_age_s=0)
    if run_id is not None:
        hub.touch(run_id)

    async def still_allowed() -> bool:
        try:
            async with runtime.db.transaction() as session:
                again = await authenticate_rover(session, token)
        except Exception:
            return False
        return again.id == rover_id

    try:
        await pump(
            websocket,
            conn,
            still_allowed=still_allowed,
            recheck_s=runtime.settings.link_recheck_s,
            # the rover deleted or its token rotated through the server: re-checked at once
            subscribe_revocations=lambda callback: runtime.row_followers.follow(
                "rovers", rover_id, callback
            ),
        )
    finally:
        if run_id is not None:
            hub.touch(run_id)


@router.post(
    "/api/runs/{run_id}/script",
    response_model=QueuedMessage,
    status_code=status.HTTP_202_ACCEPTED,
)
async def send_script(
    run_id: EntityId, body: ScriptSubmit, session: SessionDep, user: CurrentUser, hub: HubDep
) -> QueuedMessage:
    """Validate a script (422 with the line and column of each problem) and put it on the
    uplink as `/marsyard/script`: 202 with its message id and due time, once committed."""
    return await service.send_script(session, hub, user, run_id, body)


@router.get("/api/runs/{run_id}/messages", response_model=LinkMessageList)
async def list_messages(
    run_id: EntityId,
    session: SessionDep,
    user: CurrentUser,
    page: PageDep,
    direction: Annotated[Direction | None, Query()] = None,
) -> Response:
    """The run's commands and events in sending order: sent, departed, due and delivered
    times, status (`queued`, `delivered`, `late`, `expired`) and the emergency stop's bypass."""
    items, total = await service.list_messages(
        session, user, run_id, direction=direction, offset=page.offset, limit=page.limit
    )
    # a run page polls it: its rows hold ints, strings, string enums, booleans and UTC
    # datetimes, straight from typed columns
    return _MESSAGE_PAGE.response(items, total, page)


@router.post(
    "/api/runs/{run_id}/stop", response_model=QueuedMessage, status_code=status.HTTP_202_ACCEPTED
)
async def emergency_stop(
    run_id: EntityId,
    session: SessionDep,
    user: CurrentUser,
    hub: HubDep,
    body: StopRequest | None = None,
) -> QueuedMessage:
    """The teacher's emergency stop: bypasses the delay and the windows, reaches the rover at
    once (or the moment it reconnects), is listed in the messages with `bypass` true, and the
    run becomes `stopped` (what was still on its uplink expires)."""
    reason = body.reason if body else ""
    return await service.emergency_stop(session, hub, user, run_id, reason)
