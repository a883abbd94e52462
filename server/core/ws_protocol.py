"""uvicorn's websocket protocol, parsing what a socket sends a slice at a time.

uvicorn's websocket implementation (websockets' sans-I/O protocol) parses every frame that
one read brings in one callback of the event loop, and uvloop reads up to 250 KB at once:
3000 small frames (an 80-byte event each), 11-17 ms of parsing on a quiet core and 50-120 ms
on a loaded one, before the app sees the first of them and while every other socket and
timer waits. And once the app has closed the connection, uvicorn reads and parses whatever
the client had sent before it saw the close, looking for its close reply behind it: a
flooding rover had 3.5 MB buffered, 565 ms of the loop spent after it was closed for
flooding (bench/abuse.py, with the server's reads timed). That is where a legitimate
student's round trips waited during a flood, far more than in our own refusals of the
frames (a few microseconds each).

So here:
- a read is parsed `SLICE_BYTES` at a time (about 200 small frames, a millisecond); the rest
  is held, the socket not read, and the next slice parsed once the app has taken what the
  slice gave it (or at the loop's next turn when it gave nothing whole, as a slice of a large
  picture does): a socket's frames are parsed at the pace the app handles them, and the
  client that sends faster fills its own TCP window, not the server's loop turns;
- after the server's close frame, at most `CLOSE_REPLY_WITHIN_BYTES` more are read for the
  client's close reply; a client still sending past that is cut off (its connection closed,
  what it had buffered never read).
"""

from __future__ import annotations

from typing import Any

from uvicorn._types import ASGIReceiveEvent, ASGISendEvent
from uvicorn.protocols.websockets.websockets_sansio_impl import WebSocketsSansIOProtocol

# bytes of one socket parsed in one turn of the event loop: ~200 frames of 80 bytes, about a
# millisecond of websockets' parser; a large frame (a camera picture) takes several turns,
# each a memcpy and an unmasking of the slice
SLICE_BYTES = 16 * 1024
# bytes read after the server's close frame, looking for the client's close reply: what a
# client sending at any sane rate has on its way when the close reaches it
CLOSE_REPLY_WITHIN_BYTES = 64 * 1024


class SlicedWebSocketProtocol(WebSocketsSansIOProtocol):
    """uvicorn's websocket protocol (`websockets-sansio`), fed `SLICE_BYTES` at a time."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        # read from the socket and not yet parsed: `_held` from `_held_at` on; the socket is
        # not read while any is held
        self._held = b""
        self._held_at = 0
        self._feed_scheduled = False
        self._read_after_close = 0

    def _holding(self) -> bool:
        return self._held_at < len(self._held)

    def data_received(self, data: bytes) -> None:
        if self._holding():  # a read that came before the pause took hold: kept behind
            self._held = self._held[self._held_at :] + data
            self._held_at = 0
            self.transport.pause_reading()
            self._feed_later_if_untaken()
            return
        self._held, self._held_at = data, 0
        self._parse_slice()

    def _parse_slice(self) -> None:
        start, end = self._held_at, self._held_at + SLICE_BYTES
        whole = end >= len(self._held)
        data = self._held if whole and start == 0 else self._held[start:end]
        if whole:
            self._held, self._held_at = b"", 0
        else:
            self._held_at = end
            self.transport.pause_reading()
        if self.close_sent:
            self._read_after_close += len(data)
            if self._read_after_close > CLOSE_REPLY_WITHIN_BYTES:
                self._held, self._held_at = b"", 0
                self.transport.close()
                return
        super().data_received(data)
        self._feed_later_if_untaken()

    def _feed_later_if_untaken(self) -> None:
        """Parse the next slice at the loop's next turn if the app has nothing to take (the
        slice held no whole frame, or the app has closed and takes no more); otherwise the
        `receive` that empties the app's queue asks for it."""
        if self._holding() and (self.queue.empty() or self.close_sent):
            self._schedule_feed()

    def _schedule_feed(self) -> None:
        if not self._feed_scheduled:
            self._feed_scheduled = True
            self.loop.call_soon(self._feed_held)

    def _feed_held(self) -> None:
        self._feed_scheduled = False
        if self.transport.is_closing() or not self._holding():
            return
        self._parse_slice()
        if not self._holding() and (self.queue.empty() or self.close_sent):
            # all parsed and nothing left for the app to take: read the socket again
            # (otherwise the `receive` that empties the queue does, as in uvicorn)
            self.read_paused = False
            self.transport.resume_reading()

    async def receive(self) -> ASGIReceiveEvent:
        message = await self.queue.get()
        if self.queue.empty():
            if self._holding():
                self._schedule_feed()
            else:
                self.read_paused = False
                self.transport.resume_reading()
        return message

    async def send(self, message: ASGISendEvent) -> None:
        await super().send(message)
        if self.close_sent:  # the app takes no more: what is held is read for the reply
            self._feed_later_if_untaken()
