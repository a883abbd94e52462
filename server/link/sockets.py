"""Websocket shells around the link connections: authenticate, accept, pump frames, close.

Limits that hold for both endpoints (stated again in each endpoint's docstring):
- ping: the server's websocket implementation pings every 20 s and closes after 20 s without
  a pong (uvicorn's `ws_ping_interval` / `ws_ping_timeout`); per-message deflate stays off.
- one outgoing queue per connection: reliable frames never dropped, at most
  `link_reliable_queue` queued (past that the client is too slow: closed with 1013);
  telemetry and pictures at most `link_thin_queue` per topic (or the subscription's
  `queue_length`), newest wins.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import random
import weakref
from collections.abc import Awaitable, Callable
from dataclasses import dataclass
from urllib.parse import urlsplit

from fastapi import WebSocket
from starlette.websockets import WebSocketState

from server.accounts import service as accounts
from server.accounts.models import Role, User
from server.core.database import Database
from server.core.errors import AppError
from server.core.settings import Settings
from server.deps import SESSION_COOKIE, bearer_token
from server.link.connection import LinkConnection
from server.runs.service import RunAccess, get_run_for

log = logging.getLogger(__name__)

POLICY_VIOLATION = 1008
TRY_AGAIN_LATER = 1013
# periodic credential re-checks running at once in one process: past it they wait their turn,
# so that thousands of idle sockets never take the database pool from new handshakes (a
# revocation made through the server reaches the sockets at once on the bus anyway)
RECHECKS_AT_ONCE = 4
_recheck_limits: weakref.WeakKeyDictionary[asyncio.AbstractEventLoop, asyncio.Semaphore] = (
    weakref.WeakKeyDictionary()
)


def _recheck_limit() -> asyncio.Semaphore:
    loop = asyncio.get_running_loop()
    limit = _recheck_limits.get(loop)
    if limit is None:
        limit = _recheck_limits[loop] = asyncio.Semaphore(RECHECKS_AT_ONCE)
    return limit


@dataclass(frozen=True)
class Credential:
    kind: str  # "token" | "cookie"
    raw: str


def bearer(websocket: WebSocket) -> str | None:
    """A token from `Authorization: Bearer ...` or `?token=`."""
    return bearer_token(websocket) or websocket.query_params.get("token") or None


def viewer_credential(websocket: WebSocket, settings: Settings) -> Credential | str:
    """The bearer token, else the session cookie from an allowed Origin; else why not."""
    token = bearer(websocket)
    if token is not None:
        return Credential("token", token)
    cookie = websocket.cookies.get(SESSION_COOKIE)
    if not cookie:
        return "not authenticated"
    origin = websocket.headers.get("origin")
    if origin is None or not origin_allowed(origin, websocket.headers.get("host"), settings):
        return "origin not allowed"
    return Credential("cookie", cookie)


def origin_allowed(origin: str, host: str | None, settings: Settings) -> bool:
    """In the allow-list, or the page's own origin (the Host it connects to): another site's
    page can never make the browser send a matching Origin, so both are safe."""
    origin = origin.rstrip("/")
    if origin in settings.origins:
        return True
    parts = urlsplit(origin)
    return (
        parts.scheme in ("http", "https")
        and host is not None
        and parts.netloc.lower() == host.lower()
    )


class FloodBanned(Exception):
    """The person behind a credential is kept out for flooding (`key`, `wait_s` more)."""

    def __init__(self, key: str, wait_s: float) -> None:
        super().__init__(f"{key} is kept out for {wait_s:.1f} s")
        self.key, self.wait_s = key, wait_s


async def resolve_viewer(
    db: Database,
    settings: Settings,
    credential: Credential,
    run_id: int,
    banned_for: Callable[[str], float] | None = None,
) -> tuple[User, RunAccess]:
    """Who this is and what they may do with the run (raises AppError otherwise).

    With `banned_for` (the hub's), a person kept out for flooding is refused (FloodBanned)
    as soon as the credential's one query names them, before the run is read: a flooder
    reconnecting with fresh tokens (each unknown to the credential's own ban) costs that
    query, not the run's access queries and the run's set-up."""
    async with db.transaction() as session:
        if credential.kind == "token":
            user, _ = await accounts.resolve_api_token(session, credential.raw)
        else:
            user, _ = await accounts.resolve_browser_session(session, settings, credential.raw)
        if banned_for is not None:
            key = f"user:{user.id}"
            wait = banned_for(key)
            if wait > 0:
                raise FloodBanned(key, wait)
        _, access = await get_run_for(session, user, run_id)
    return user, access


def may_see_undelayed(user: User, access: RunAccess) -> bool:
    return access is not RunAccess.observer and user.role in (Role.teacher, Role.admin)


def frame_sender(websocket: WebSocket) -> Callable[[str | bytes], Awaitable[None]]:
    """Text frames for JSON, binary frames for a subscription's CBOR form."""
    send_text, send_bytes = websocket.send_text, websocket.send_bytes

    async def send(frame: str | bytes) -> None:
        if isinstance(frame, str):
            await send_text(frame)
        else:
            await send_bytes(frame)

    return send


async def reject(websocket: WebSocket, reason: str) -> None:
    """Refuse before accepting: the handshake answers 403."""
    await websocket.close(code=POLICY_VIOLATION, reason=reason[:120])


async def pump(
    websocket: WebSocket,
    conn: LinkConnection,
    *,
    still_allowed: Callable[[], Awaitable[bool]],
    recheck_s: float,
    subscribe_revocations: Callable[[Callable[[], None]], Callable[[], None]] | None = None,
) -> None:
    """Feed frames to `conn`, drain its outbox, and close when told, too slow or revoked.
    Meanwhile a flood of any of its sender's keys closes it too (`conn.flood_keys`)."""
    conn.file_under_flood_keys()
    closing: asyncio.Future[tuple[int, str]] = asyncio.get_running_loop().create_future()

    def close_with(code: int, reason: str) -> None:
        if not closing.done():
            closing.set_result((code, reason))

    conn.on_kick = close_with

    async def check() -> None:
        try:
            async with _recheck_limit():
                allowed = await still_allowed()
        except Exception:  # the database is busy or gone: check again on the next tick
            log.exception("link credential re-check failed")
            return
        if not allowed:
            close_with(POLICY_VIOLATION, "credentials revoked or access removed")

    checks: set[asyncio.Task[None]] = set()
    loop = asyncio.get_running_loop()

    def start_check() -> None:
        task = loop.create_task(check())
        checks.add(task)
        task.add_done_callback(checks.discard)

    # a timer rather than a sleeping task per connection: idle sockets stay small
    timer: list[asyncio.TimerHandle] = []

    def tick() -> None:
        start_check()
        timer[0] = loop.call_later(recheck_s, tick)

    # the first at a random point of the period: sockets opened together (a class joining,
    # a server restarting) are not all re-checked in the same instant, period after period
    timer.append(loop.call_later(recheck_s * random.uniform(0.05, 1.0), tick))

    def on_revocation() -> None:
        # notify may run in a worker thread (a sync background task): hop onto our loop
        loop.call_soon_threadsafe(start_check)

    async def receive() -> None:
        while True:
            message = await websocket.receive()
            if message["type"] == "websocket.disconnect":
                return
            data = message.get("text")
            if data is None:
                data = message.get("bytes") or b""
            try:
                await conn.handle(data)
            except Exception:  # a bug must not end a healthy connection
                log.exception("link frame handling failed")
                conn.error("internal error handling this message")
            if conn.kicked is not None:
                # closed by the server (a flood: its own or another connection's of the same
                # sender): read no more. Left to the send task to notice the kick, a flooder's
                # frames were read for a few more turns of a loaded loop: 480 to 680 frames
                # of a ten-socket flood, about as many as before it was judged
                return

    async def send() -> None:
        await conn.outbox.run()
        if conn.outbox.overflowed:
            close_with(TRY_AGAIN_LATER, "too slow: the outgoing queue is full")
        elif conn.kicked is not None:
            close_with(*conn.kicked)

    unsubscribe = subscribe_revocations(on_revocation) if subscribe_revocations else None
    tasks = [
        asyncio.create_task(receive(), name=f"link-recv-{conn.conn_id}"),
        asyncio.create_task(send(), name=f"link-send-{conn.conn_id}"),
    ]
    try:
        waiting: list[asyncio.Future[object]] = [*tasks, closing]  # type: ignore[list-item]
        await asyncio.wait(waiting, return_when=asyncio.FIRST_COMPLETED)
    finally:
        timer[0].cancel()
        if unsubscribe is not None:
            unsubscribe()
        conn.close()
        for task in [*tasks, *checks]:
            task.cancel()
        for task in tasks:
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await task
        code, reason = closing.result() if closing.done() else (1000, "")
        if websocket.application_state is WebSocketState.CONNECTED:
            with contextlib.suppress(Exception):
                await websocket.close(code=code, reason=reason)


def still_allowed_viewer(
    db: Database, settings: Settings, credential: Credential, run_id: int, user: User
) -> Callable[[], Awaitable[bool]]:
    async def check() -> bool:
        try:
            again, _access = await resolve_viewer(db, settings, credential, run_id)
        except AppError:
            return False
        return again.id == user.id and again.role is user.role

    return check
