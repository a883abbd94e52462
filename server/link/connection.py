"""What both link peers share: protocol state, an outbox, subscriptions, status replies.

A connection turns parsed ops into hub calls and answers problems with a `status` frame
carrying the offending frame's id (if the client asked for statuses with `set_level`);
nothing here closes a healthy connection. The websocket itself is a thin shell
(`sockets.py`): it feeds frame text to `handle` and drains `outbox` to the socket. The two
peers are `viewer.ViewerConnection` and `rover.RoverConnection`.
"""

from __future__ import annotations

import asyncio
import itertools
import time
import uuid
from collections.abc import Callable
from typing import Any

from server.core.errors import AppError
from server.link import protocol as p
from server.link.hub import Hub
from server.link.outbox import Outbox
from server.link.protocol import StatusLevel as Level
from server.link.senders import REFUSAL_BURSTS, SENDER_FRAME_SHARE, SenderFrames

_ids = itertools.count(1)
# connection ids are unique across processes: a reply or status addressed to one crosses the
# bus to whichever process holds it
_PROCESS = uuid.uuid4().hex[:10]
# frames dropped unread in a row between two turns of the event loop (see `handle`): about
# a tenth of a millisecond of them
DROPPED_A_TURN = 32


class LinkConnection:
    """What both peers share: protocol state, outbox, subscriptions, status replies."""

    def __init__(self, hub: Hub, send: Callable[[str | bytes], Any], max_bytes: int) -> None:
        settings = hub.settings
        self.hub = hub
        self.max_bytes = max_bytes
        self.state = p.ProtocolState()
        self.outbox = Outbox(
            send,
            reliable_max=settings.link_reliable_queue,
            thin_max=settings.link_thin_queue,
            max_bytes=settings.link_outbox_max_bytes,
        )
        self.conn_id = f"{_PROCESS}.{next(_ids)}"
        self.channel = f"conn:{self.conn_id}"
        self.subscriptions: dict[str, Callable[[], None]] = {}
        self._own = hub.bus.subscribe(self.channel, self._put)
        # statuses the hub reports later (expiry): filtered by this client's level
        self._own_status = hub.bus.subscribe(f"status:{self.conn_id}", self._put_status)
        # set when the server ends the connection: (websocket close code, reason); and who
        # is told at once (the socket's pump, which closes it: see `kick`)
        self.kicked: tuple[int, str] | None = None
        self.on_kick: Callable[[int, str], None] | None = None
        self._frames: p.RateLimiter | None = None
        # who is kept out for a while after a flood: the person or rover, and the credential
        # (checked before the database is asked who it is); a flood closes every connection
        # of the same keys (`hub.senders` files this one under them while it is pumped)
        self.flood_keys: list[str] = []
        self._filed_under: tuple[str, ...] = ()
        # refused frames a client may send before it counts as flooding (see limit_frames)
        self._refusals: p.RateLimiter | None = None
        # the frame limits given (and the sender's share of them), and (once filed under
        # its keys) what the sender's connections share: its frames and its refusals
        self._frame_limits: tuple[float, float, float] | None = None
        self._sender: SenderFrames | None = None
        # the client was told its frames are being dropped (once, until one is accepted)
        self._told_dropping = False
        self._dropped_in_a_row = 0

    def file_under_flood_keys(self) -> None:
        """From now on a flood of any of `flood_keys` closes this connection too (ten sockets
        of one person each had a budget of refusals to spend before)."""
        self.hub.senders.discard(self, self._filed_under)
        self._filed_under = tuple(self.flood_keys)
        self.hub.senders.add(self, self._filed_under)
        self._share_frames()

    def _share_frames(self) -> None:
        """Count this connection's frames in its sender's shared allowance too."""
        if self._frame_limits is not None and self._filed_under:
            self._sender = self.hub.senders.frames_of(self._filed_under[0], *self._frame_limits)

    def kick(self, code: int, reason: str) -> None:
        """End the connection from the server side (the shell closes the socket, told at
        once through `on_kick`, not once its send task has noticed the closed outbox: a
        flooder's frames are read until the close goes out)."""
        self.kicked = (code, reason)
        self.outbox.close()
        if self.on_kick is not None:
            self.on_kick(code, reason)

    def _put(self, frame: str, thin: bool) -> None:
        self.outbox.put(frame)

    def _put_status(self, frame: str, thin: bool) -> None:
        if self.state.wants(Level.warning):
            self.outbox.put(frame)

    def status(self, level: Level, message: str, frame_id: p.Id = None, **extra: Any) -> None:
        frame = self.state.status(level, message, frame_id, **extra)
        if frame is not None:
            self.outbox.put(frame)

    def error(self, message: str, frame_id: p.Id = None) -> None:
        self.status(Level.error, message, frame_id)

    def limit_frames(
        self, per_s: float, burst: float, sender_share: float = SENDER_FRAME_SHARE
    ) -> None:
        """At most `per_s` frames a second (`burst` at once), counted before anything is
        parsed: one client's flood costs the others little. Past the limit, refusals are
        counted in a bucket of their own (a burst, `senders.REFUSAL_BURSTS`, refilled at
        `per_s`): a client that keeps sending at more than about twice the limit empties it
        and is flooding, not bursting. The connection is then closed (1008), and the same
        client may not connect again for `link_flood_ban_s`. (Counting refusals in a row
        instead misses a flood that lets a frame through now and then, which every flood
        faster than the limit does.)

        Once filed under its flood keys, a frame also takes from its sender's allowance
        (`senders.SenderFrames`: `sender_share` times one connection's, twice unless said),
        and refusals are counted in the sender's one budget: ten sockets of a person are
        closed after one budget of refusals in all, not one each, and together have two
        connections' frames parsed, not ten (measured in bench/abuse.py: the ten-socket
        flood was read and parsed for a second and more of a loaded machine's time, while
        the student's round trips waited for a core)."""
        self._frames = p.RateLimiter(per_s, burst)
        self._refusals = p.RateLimiter(per_s, REFUSAL_BURSTS * burst)
        self._frame_limits = (per_s, burst, sender_share)
        self._share_frames()

    async def handle(self, text: str | bytes) -> None:
        if self._dropped_unread():
            # a few microseconds each: a run of them gives the loop a turn every
            # DROPPED_A_TURN, so that a flood buffered behind a busy server spends its
            # refusals at once and is closed, rather than at the pace of the loop's turns
            # (one a frame, as a handled frame gets, let a flood processed at less than
            # twice the limit, by a loaded server, go on for ever)
            self._dropped_in_a_row += 1
            if self._dropped_in_a_row % DROPPED_A_TURN == 0:
                await asyncio.sleep(0)
            return
        self._dropped_in_a_row = 0
        sender = self._sender
        if sender is not None:
            # one frame of a sender's a turn of the loop, over all its connections: ten
            # sockets of one person get the turns one socket gets, not ten times as many (a
            # ten-socket flood's accepted burst, 193 us a command, was handled ten a turn
            # while every stage of another student's round trip waited for the turn's end)
            await sender.turn()
            if self.kicked is not None:
                return
        try:
            await self._handle(text)
        finally:
            # the socket's next frame may be buffered already, and reading it does not give
            # the loop a turn: a flood of them (ten sockets' worth, each a burst) would be
            # handled back to back while every other socket's frames waited behind
            await asyncio.sleep(0)

    def _flooded(self) -> None:
        """Close this connection and every other one of the same person or rover (or
        credential), and keep them out for `link_flood_ban_s`."""
        self.kick(1008, "flooding: far past the frame rate limit")
        for key in self.flood_keys:
            self.hub.ban(key)
        for other in self.hub.senders.under(self.flood_keys):
            if other.kicked is None:
                other.kick(1008, "flooding: another connection of yours flooded")

    def _dropped_unread(self) -> bool:
        """Whether the frame is dropped before it is read: its connection is closing, or it
        is past the frame rate limit (counted towards a flood, see `limit_frames`)."""
        if self.kicked is not None:
            return True
        if self._frames is None:
            return False
        now = time.monotonic()
        sender = self._sender
        if self._frames.allow(now) and (sender is None or sender.frames.allow(now)):
            self._told_dropping = False
            return False
        refusals = self._refusals if sender is None else sender.refusals
        assert refusals is not None
        if not refusals.allow(now):
            self._flooded()
        elif not self._told_dropping:
            self._told_dropping = True
            self.error("rate limit: too many frames, these are dropped")
        return True

    async def _handle(self, text: str | bytes) -> None:
        op = p.parse_frame(text, self.max_bytes)
        if isinstance(op, p.ProtocolError):
            self.status(op.level, op.message, op.id)
            return
        if isinstance(op, p.SetLevel):
            self.state.apply(op)
            return
        if isinstance(op, p.Status):
            return
        if isinstance(op, p.Unsubscribe):
            unsubscribe = self.subscriptions.pop(op.topic, None)
            if unsubscribe is not None:
                unsubscribe()
            return
        try:
            await self.dispatch(op)
        except AppError as exc:  # a limit or a refusal: the sender hears why, nothing was sent
            self.error(str(exc.detail), getattr(op, "id", None))

    async def dispatch(self, op: p.Op) -> None:
        raise NotImplementedError

    def subscribe_channel(
        self,
        key: str,
        channel: str,
        throttle_ms: int = 0,
        queue_length: int = 0,
        encode: Callable[[str], str | bytes] | None = None,
    ) -> None:
        """Deliver `channel` to this client; `encode` gives each frame the client's form."""
        previous = self.subscriptions.pop(key, None)
        if previous is not None:
            previous()
        handler = self._handler(key, throttle_ms, queue_length)
        if encode is not None:
            plain = handler

            def handler(frame: str | bytes, thin: bool) -> None:
                plain(encode(frame) if isinstance(frame, str) else frame, thin)

        self.subscriptions[key] = self.hub.bus.subscribe(channel, handler)

    def _handler(
        self, key: str, throttle_ms: int, queue_length: int
    ) -> Callable[[str | bytes, bool], None]:
        outbox = self.outbox
        thin_max = queue_length or None
        if throttle_ms <= 0:

            def put(frame: str | bytes, thin: bool) -> None:
                outbox.put(frame, key if thin else None, thin_max)

            return put
        interval = throttle_ms / 1000.0
        last = [0.0]
        pending: list[str | bytes | None] = [None]

        def flush_pending() -> None:
            frame = pending[0]
            if frame is not None:
                pending[0] = None
                last[0] = time.monotonic()
                outbox.put(frame, key, thin_max)

        def throttled(frame: str | bytes, thin: bool) -> None:
            if not thin:  # commands and events are never throttled away
                outbox.put(frame)
                return
            now = time.monotonic()
            if now - last[0] >= interval and pending[0] is None:
                last[0] = now
                outbox.put(frame, key, thin_max)
                return
            if pending[0] is None:
                asyncio.get_running_loop().call_later(
                    max(0.0, interval - (now - last[0])), flush_pending
                )
            pending[0] = frame  # newest wins within the throttle interval

        return throttled

    def close(self) -> None:
        for unsubscribe in self.subscriptions.values():
            unsubscribe()
        self.subscriptions.clear()
        self._own()
        self._own_status()
        self.outbox.close()
        self.hub.senders.discard(self, self._filed_under)
        self._filed_under = ()
        self._sender = None


def ack(
    conn: LinkConnection, op_id: p.Id, future: asyncio.Future[None] | None, **extra: Any
) -> None:
    """Acknowledge (status info) once the message is committed; report a failed commit."""

    def done(result: asyncio.Future[None]) -> None:
        if result.cancelled() or result.exception() is not None:
            conn.status(Level.error, "not stored: the server could not commit it", op_id)
        else:
            conn.status(Level.info, "queued", op_id, **extra)

    if future is None:
        conn.status(Level.info, "queued", op_id, **extra)
    else:
        future.add_done_callback(done)
