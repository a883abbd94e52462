"""The rover's side of the link: a rosbridge v2 core that does no I/O, and a websocket shell.

`LinkCore` turns the server's frames into typed `Inbound` commands (validated with
`rover_agent.msgs`) and acknowledgements, and builds the frames the rover sends: `hello()` on
every (re)connect (ask for statuses, advertise the down topics, subscribe to the command
topics), `publish(topic, msg, id)`. `Outbox` holds what waits to be sent: events in order and
kept until the server acknowledges them (sent again after a reconnect with the same id, which
the server recognises, so each arrives once); telemetry bounded, oldest dropped first; camera
frames newest-wins per topic, so they are the first thing thinned when the link is slow.
`LinkClient` is the thin `websockets` shell: it reconnects with exponential backoff, sends the
outbox in order, paced (`Pacing`), and hands every inbound command to a callback.

Pacing: a server judges a sender whose frames past its burst keep being refused a flood, and
bans it. A rover back from an outage may hold thousands of events, so the link never sends
as fast as the socket takes them: every frame takes a token of a bucket kept below a server's
defaults (and across reconnects, as the server keeps its own), every event one of a second
bucket below the server's stored-event limit (a refused one would be stored after those sent
behind it), and at most `events_in_flight` events wait for their acknowledgement, so that
their pace follows the server's answers. A quiet rover never empties the buckets: its frames
go at once. When the server still says it dropped frames, or refuses an event for its rate,
that bucket halves (its numbers were tighter than ours) and what it dropped or refused is
sent again, in order.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import time
from collections import OrderedDict, deque
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any, Literal

import websockets

from rover_agent.msgs import ESTOP_TOPIC, MessageError, RosMessage, topic_spec

log = logging.getLogger(__name__)

COMMAND_TOPICS = ("/cmd_vel", "/marsyard/script")
DOWN_TOPICS = ("/odom", "/marsyard/events", "/marsyard/status")
# a server closes a rover it does not know with this code: retrying soon is pointless
REFUSED_CODES = frozenset({1008, 4001, 4003})
# every event's frame id starts so, which tells its acknowledgement from other statuses
EVENT_ID_PREFIX = "ev-"
RATE_LIMITED_RETRY_S = 1.0
# the server's notice that it dropped frames past its frame rate limit, unread (no id)
FRAMES_DROPPED = "rate limit: too many frames"
# halved on every such notice, the bucket keeps at least this share of its configured pace
SLOWEST_SHARE = 1 / 8

Kind = Literal["event", "telemetry", "frame"]


@dataclass(frozen=True)
class Inbound:
    """A command from Earth: its topic, validated message and the frame's id ("" if none)."""

    topic: str
    message: RosMessage
    frame_id: str


@dataclass(frozen=True)
class Acked:
    """The server stored the frame the rover sent with this id, or refused it (`refusal`:
    why, e.g. no run is active; it would be refused again, so it is not resent)."""

    frame_id: str
    refusal: str = ""


@dataclass(frozen=True)
class Problem:
    """A frame the core could not use, and why (logged, never fatal)."""

    text: str


def _frame(**fields: Any) -> str:
    return json.dumps(fields, separators=(",", ":"))


class LinkCore:
    """rosbridge frames in, `Inbound` / `Acked` / `Problem` out; frames to send built here."""

    def __init__(self, down_topics: Iterable[str] = DOWN_TOPICS) -> None:
        self.down_topics = tuple(down_topics)

    def hello(self) -> list[str]:
        """The frames to send after every connect: statuses, advertise, subscribe."""
        frames = [_frame(op="set_level", level="info")]  # acknowledgements come as statuses
        for topic in self.down_topics:
            spec = topic_spec(topic)
            assert spec is not None, topic
            frames.append(_frame(op="advertise", id=f"adv:{topic}", topic=topic, type=spec.type))
        for topic in COMMAND_TOPICS:
            spec = topic_spec(topic)
            assert spec is not None
            frames.append(_frame(op="subscribe", id=f"sub:{topic}", topic=topic, type=spec.type))
        return frames

    def publish(self, topic: str, msg: dict[str, Any], frame_id: str = "") -> str:
        if frame_id:
            return _frame(op="publish", id=frame_id, topic=topic, msg=msg)
        return _frame(op="publish", topic=topic, msg=msg)

    def receive(self, text: str | bytes) -> Inbound | Acked | Problem | None:
        """One frame from the server: a command, an acknowledgement, a problem, or None."""
        try:
            frame = json.loads(text)
        except ValueError:
            return Problem("frame is not JSON")
        if not isinstance(frame, dict):
            return Problem("frame is not a JSON object")
        op = frame.get("op")
        if op == "status":
            level, frame_id = frame.get("level"), frame.get("id")
            if level == "info" and frame.get("msg") == "queued" and isinstance(frame_id, str):
                return Acked(frame_id)
            if level == "info":
                return None
            if isinstance(frame_id, str) and frame_id.startswith(EVENT_ID_PREFIX):
                return Acked(frame_id, f"{level}: {frame.get('msg')}")
            return Problem(f"server status {level}: {frame.get('msg')} (id {frame_id})")
        if op != "publish":
            return Problem(f"unexpected op {op!r}")
        topic, frame_id = frame.get("topic"), frame.get("id")
        frame_id = str(frame_id) if frame_id is not None else ""
        if topic == ESTOP_TOPIC.name:
            model: type[RosMessage] = ESTOP_TOPIC.model
        elif topic in COMMAND_TOPICS:
            spec = topic_spec(topic)
            assert spec is not None
            model = spec.model
        else:
            return Problem(f"publish on {topic!r}, which is not a command topic")
        try:
            return Inbound(topic, model.from_ros(frame.get("msg")), frame_id)
        except MessageError as error:
            return Problem(f"bad message on {topic}: {error}")


@dataclass(frozen=True)
class Pacing:
    """How fast the link sends: `frames_per_s` (bursts of `frame_burst`), well inside a Mars
    Yard server's defaults (400 a second, a burst of 800); of them events `events_per_s`
    (bursts of `event_burst`), inside the server's 50 stored a second, a burst of 200; and at
    most `events_in_flight` events sent and not yet acknowledged."""

    frames_per_s: float = 200.0
    frame_burst: float = 100.0
    events_per_s: float = 40.0
    event_burst: float = 100.0
    events_in_flight: int = 50


class Bucket:
    """A token bucket (of frames, or events); `slow_down()` halves it (not below
    `SLOWEST_SHARE` of what it was made with)."""

    def __init__(self, per_s: float, burst: float, now: float) -> None:
        self.full_per_s, self.full_burst = per_s, burst
        self.per_s, self.burst = per_s, burst
        self.tokens, self.updated_at = burst, now

    def _refill(self, now: float) -> None:
        self.tokens = min(self.burst, self.tokens + (now - self.updated_at) * self.per_s)
        self.updated_at = now

    def wait_s(self, now: float) -> float:
        """How long until a frame may go (0: now)."""
        self._refill(now)
        return 0.0 if self.tokens >= 1 else (1 - self.tokens) / self.per_s

    def take(self, now: float) -> None:
        self._refill(now)
        self.tokens -= 1

    def slow_down(self, now: float) -> None:
        self._refill(now)
        self.per_s = max(self.full_per_s * SLOWEST_SHARE, self.per_s / 2)
        self.burst = max(1.0, self.full_burst * SLOWEST_SHARE, self.burst / 2)
        self.tokens = min(self.tokens, 0.0)  # the server's bucket is empty: so is ours


@dataclass
class _Entry:
    kind: Kind
    frame: str
    key: str  # an event's id, a frame's topic, "" for telemetry
    seq: int = 0  # events: the order they were made in, kept when one is sent again


class Outbox:
    """What waits to be sent, in order (see the module docstring for what is thinned)."""

    def __init__(self, max_telemetry: int = 100) -> None:
        self.max_telemetry = max_telemetry
        self.queue: deque[_Entry] = deque()
        self.unacked: OrderedDict[str, _Entry] = OrderedDict()  # event id -> it, sent
        self.dropped = 0
        self._telemetry = 0
        self._events = 0  # in the queue (a backlog may hold thousands: never counted by a scan)
        self._seq = 0

    def __len__(self) -> int:
        return len(self.queue)

    @property
    def events_waiting(self) -> int:
        """Events not yet acknowledged by the server, sent or not."""
        return len(self.unacked) + self._events

    def put(self, kind: Kind, frame: str, key: str = "") -> None:
        if kind == "frame":
            for index, entry in enumerate(self.queue):
                if entry.kind == "frame" and entry.key == key:  # newest wins per camera
                    del self.queue[index]
                    self.dropped += 1
                    break
        self._seq += 1
        self.queue.append(_Entry(kind, frame, key, self._seq))
        if kind == "event":
            self._events += 1
        if kind != "telemetry":
            return
        self._telemetry += 1
        if self._telemetry > self.max_telemetry:
            oldest = next(i for i, e in enumerate(self.queue) if e.kind == "telemetry")
            del self.queue[oldest]
            self._telemetry -= 1
            self.dropped += 1

    def take(self, events: bool = True) -> _Entry | None:
        """The next entry to send, taken off the queue: its head, or while no event may go
        (`events` false: the window of unacknowledged ones is full) the first that is not
        one. A taken event waits in `unacked` for its acknowledgement."""
        if not self.queue:
            return None
        if events or self.queue[0].kind != "event":
            entry = self.queue.popleft()
        elif len(self.queue) == self._events:  # only events wait
            return None
        else:
            index = next(i for i, e in enumerate(self.queue) if e.kind != "event")
            entry = self.queue[index]
            del self.queue[index]
        if entry.kind == "telemetry":
            self._telemetry -= 1
        elif entry.kind == "event":
            self._events -= 1
            self.unacked[entry.key] = entry
        return entry

    def untake(self, entry: _Entry) -> None:
        """A taken telemetry message or frame that could not be sent goes back in front."""
        if entry.kind != "event":
            self.queue.appendleft(entry)
            self._telemetry += entry.kind == "telemetry"

    def ack(self, key: str) -> bool:
        return self.unacked.pop(key, None) is not None

    def unanswered_before(self, key: str) -> list[str]:
        """The events sent before `key` and still unacknowledged (those the server dropped
        unread, as its answers come in the order it read them)."""
        if key not in self.unacked:
            return []
        before = []
        for other in self.unacked:
            if other == key:
                break
            before.append(other)
        return before

    def retry(self, *keys: str) -> int:
        """Events the server refused for now (a rate limit) or dropped go back to the queue,
        in the order they were made, ahead of those never sent; how many did."""
        back = 0
        for key in keys:
            entry = self.unacked.pop(key, None)
            if entry is None:
                continue
            index = next(
                (i for i, e in enumerate(self.queue) if e.kind == "event" and e.seq > entry.seq),
                len(self.queue),
            )
            self.queue.insert(index, entry)
            self._events += 1
            back += 1
        return back

    def resend_unacked(self) -> None:
        """After a reconnect: what was sent but never acknowledged goes first, in order."""
        for entry in reversed(self.unacked.values()):
            self.queue.appendleft(entry)
        self._events += len(self.unacked)
        self.unacked.clear()

    def pending_events(self) -> list[tuple[str, str]]:
        """(id, frame) of every event not acknowledged, oldest first, to keep on disk."""
        events = [*self.unacked.values(), *(e for e in self.queue if e.kind == "event")]
        return [(e.key, e.frame) for e in events]


@dataclass(frozen=True)
class Backoff:
    """Reconnect delays [s]: first, doubling up to most."""

    first_s: float = 0.2
    most_s: float = 10.0

    def delay(self, attempt: int) -> float:
        return min(self.most_s, self.first_s * 2.0 ** min(attempt, 30))


def rover_url(server: str) -> str:
    """The rover socket's URL from the server's base URL (http -> ws, https -> wss)."""
    base = server.rstrip("/")
    for old, new in (("https://", "wss://"), ("http://", "ws://")):
        if base.startswith(old):
            base = new + base[len(old) :]
    if not base.startswith(("ws://", "wss://")):
        raise ValueError(f"server URL must start with http(s):// or ws(s)://, got {server!r}")
    return base + "/ws/rover"


class LinkClient:
    """The websocket shell around `LinkCore`: reconnects, sends the outbox, reads commands.

    `state` is "connecting", "up", "down" or "refused" (the server refused the token: retried
    with the longest backoff, never in a tight loop); `last_error` says why it is not up.
    """

    def __init__(
        self,
        url: str,
        token: str,
        on_inbound: Callable[[Inbound], None],
        backoff: Backoff = Backoff(),
        outbox: Outbox | None = None,
        core: LinkCore | None = None,
        on_acked: Callable[[], None] | None = None,
        pacing: Pacing = Pacing(),
    ) -> None:
        self.url, self.token, self.on_inbound, self.backoff = url, token, on_inbound, backoff
        self.core = core or LinkCore()
        self.outbox = outbox or Outbox()
        self.on_acked = on_acked
        self.pacing = pacing
        # one bucket for every connection: the server keeps a rover's across reconnects too
        now = time.monotonic()
        self.frames = Bucket(pacing.frames_per_s, pacing.frame_burst, now)
        self.events = Bucket(pacing.events_per_s, pacing.event_burst, now)
        self._events_held_until = 0.0  # refused for now (a rate limit): none sent till then
        self.connected = asyncio.Event()
        self.state = "connecting"
        self.last_error = ""
        self._wake = asyncio.Event()
        self._stop = asyncio.Event()
        self._socket: websockets.ClientConnection | None = None

    def publish(self, topic: str, msg: dict[str, Any], kind: Kind, key: str = "") -> None:
        """Queue a message; an event's `key` is its frame id (unique, kept across restarts)."""
        frame = self.core.publish(topic, msg, key if kind == "event" else "")
        self.outbox.put(kind, frame, key or (topic if kind == "frame" else ""))
        self._wake.set()

    async def run(self) -> None:
        """Connect, and reconnect with backoff, until `close()`."""
        attempt = 0
        while not self._stop.is_set():
            refused = False
            try:
                async with websockets.connect(
                    self.url,
                    additional_headers={"Authorization": f"Bearer {self.token}"},
                    compression=None,
                    open_timeout=10,
                    max_size=2**20,
                ) as socket:
                    attempt = 0
                    await self._session(socket)
                    self.last_error = "the server closed the connection"
            except websockets.exceptions.InvalidStatus as error:
                status = error.response.status_code
                refused = status in (401, 403)
                self.last_error = f"the server refused the connection (HTTP {status})"
            except websockets.exceptions.ConnectionClosed as error:
                code = error.rcvd.code if error.rcvd else None
                refused = code in REFUSED_CODES
                reason = error.rcvd.reason if error.rcvd else ""
                self.last_error = f"closed by the server ({code} {reason})".strip()
            except (OSError, TimeoutError, websockets.exceptions.WebSocketException) as error:
                self.last_error = f"{type(error).__name__}: {error}"
            finally:
                self._socket = None
                self.connected.clear()
            if self._stop.is_set():
                break
            self.state = "refused" if refused else "down"
            delay = self.backoff.most_s if refused else self.backoff.delay(attempt)
            log.warning("link %s (%s); retrying in %.1f s", self.state, self.last_error, delay)
            attempt += 1
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(self._stop.wait(), delay)

    async def _session(self, socket: websockets.ClientConnection) -> None:
        for frame in self.core.hello():
            await self._paced()
            await socket.send(frame)
        self._socket = socket
        self.outbox.resend_unacked()
        self.connected.set()
        self.state, self.last_error = "up", ""
        log.info("link up: %s", self.url)
        reader = asyncio.create_task(self._read(socket), name="link-read")
        try:
            while not self._stop.is_set() and not reader.done():
                self._wake.clear()
                wait_s = await self._send_some(socket, reader)
                waker = asyncio.create_task(self._wake.wait())
                await asyncio.wait(
                    {waker, reader}, timeout=wait_s, return_when=asyncio.FIRST_COMPLETED
                )
                waker.cancel()
            if reader.done():
                reader.result()  # re-raise the reader's connection error
        finally:
            reader.cancel()

    async def _paced(self) -> None:
        """Wait for the bucket's next token, and take it."""
        wait_s = self.frames.wait_s(time.monotonic())
        if wait_s > 0:  # (nothing else takes from it while the hello is sent)
            await asyncio.sleep(wait_s)
        self.frames.take(time.monotonic())

    async def _send_some(
        self, socket: websockets.ClientConnection, reader: asyncio.Task[None]
    ) -> float | None:
        """Send what may go now; how long until more may (None: until something changes,
        a message queued or an event acknowledged)."""
        while self.outbox and not reader.done():
            now = time.monotonic()
            wait_s = self.frames.wait_s(now)
            if wait_s > 0:
                return wait_s
            held_s = max(self._events_held_until - now, self.events.wait_s(now))
            events = held_s <= 0 and len(self.outbox.unacked) < self.pacing.events_in_flight
            entry = self.outbox.take(events)
            if entry is None:  # only events wait, and none may go
                return held_s if held_s > 0 else None
            self.frames.take(now)
            if entry.kind == "event":
                self.events.take(now)
            try:
                await socket.send(entry.frame)
            except BaseException:
                self.outbox.untake(entry)  # (a taken event is sent again after a reconnect)
                raise
        return None

    async def _read(self, socket: websockets.ClientConnection) -> None:
        async for text in socket:
            item = self.core.receive(text)
            if isinstance(item, Inbound):
                self.on_inbound(item)
            elif isinstance(item, Acked) and "rate limit" in item.refusal:
                # not refused for what it is but for when: sent again, in order, in a while,
                # and no other event before then (they would be refused too)
                now = time.monotonic()
                if self._events_held_until <= now:  # once for the events sent together
                    self.events.slow_down(now)
                    log.warning(
                        "%s; sending at most %.0f events a second", item.refusal, self.events.per_s
                    )
                self._events_held_until = now + RATE_LIMITED_RETRY_S
                self.outbox.retry(item.frame_id)
                self._wake.set()
            elif isinstance(item, Acked):
                if item.refusal:
                    log.warning("event %s refused by the server: %s", item.frame_id, item.refusal)
                else:  # answers come in the order the server read the frames
                    dropped = self.outbox.unanswered_before(item.frame_id)
                    if dropped:
                        log.warning("%d event(s) dropped by the server: sent again", len(dropped))
                        self.outbox.retry(*dropped)
                if self.outbox.ack(item.frame_id) and self.on_acked is not None:
                    self.on_acked()
                self._wake.set()  # the window has room again
            elif isinstance(item, Problem) and FRAMES_DROPPED in item.text:
                # its limits are tighter than ours: slow down before it judges this a flood
                self.frames.slow_down(time.monotonic())
                log.warning(
                    "%s; sending at most %.0f frames a second", item.text, self.frames.per_s
                )
            elif isinstance(item, Problem):
                log.warning("%s", item.text)

    async def flush(self, timeout_s: float) -> bool:
        """Wait until the outbox is sent and every event acknowledged, or `timeout_s`."""
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout_s
        while self.outbox.events_waiting or len(self.outbox):
            if loop.time() >= deadline:
                return False
            self._wake.set()
            await asyncio.sleep(0.02)
        return True

    async def close(self) -> None:
        self._stop.set()
        self._wake.set()
        if self._socket is not None:
            await self._socket.close()
