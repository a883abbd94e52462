"""The rover's side of the link: a rosbridge v2 core that does no I/O, and a websocket shell.

`LinkCore` turns the server's frames into typed `Inbound` commands (validated with
`rover_agent.msgs`) and acknowledgements, and builds the frames the rover sends: `hello()` on
every (re)connect (ask for statuses, advertise the down topics, subscribe to the command
topics), `publish(topic, msg, id)`. `Outbox` holds what waits to be sent: events in order and
kept until the server acknowledges them (sent again after a reconnect with the same id, which
the server recognises, so each arrives once); telemetry bounded, oldest dropped first; camera
frames newest-wins per topic, so they are the first thing thinned when the link is slow.
`LinkClient` is the thin `websockets` shell: it reconnects with exponential backoff, sends the
outbox in order and hands every inbound command to a callback.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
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


@dataclass
class _Entry:
    kind: Kind
    frame: str
    key: str  # an event's id, a frame's topic, "" for telemetry


class Outbox:
    """What waits to be sent, in order (see the module docstring for what is thinned)."""

    def __init__(self, max_telemetry: int = 100) -> None:
        self.max_telemetry = max_telemetry
        self.queue: deque[_Entry] = deque()
        self.unacked: OrderedDict[str, str] = OrderedDict()  # event id -> frame, sent
        self.dropped = 0
        self._telemetry = 0

    def __len__(self) -> int:
        return len(self.queue)

    @property
    def events_waiting(self) -> int:
        """Events not yet acknowledged by the server, sent or not."""
        return len(self.unacked) + sum(e.kind == "event" for e in self.queue)

    def put(self, kind: Kind, frame: str, key: str = "") -> None:
        if kind == "frame":
            for index, entry in enumerate(self.queue):
                if entry.kind == "frame" and entry.key == key:  # newest wins per camera
                    del self.queue[index]
                    self.dropped += 1
                    break
        self.queue.append(_Entry(kind, frame, key))
        if kind != "telemetry":
            return
        self._telemetry += 1
        if self._telemetry > self.max_telemetry:
            oldest = next(i for i, e in enumerate(self.queue) if e.kind == "telemetry")
            del self.queue[oldest]
            self._telemetry -= 1
            self.dropped += 1

    def peek(self) -> str:
        return self.queue[0].frame

    def pop(self) -> None:
        """The head was sent: events wait for their acknowledgement, the rest is done."""
        entry = self.queue.popleft()
        if entry.kind == "telemetry":
            self._telemetry -= 1
        elif entry.kind == "event":
            self.unacked[entry.key] = entry.frame

    def ack(self, key: str) -> bool:
        return self.unacked.pop(key, None) is not None

    def resend_unacked(self) -> None:
        """After a reconnect: what was sent but never acknowledged goes first, in order."""
        for key, frame in reversed(self.unacked.items()):
            self.queue.appendleft(_Entry("event", frame, key))
        self.unacked.clear()

    def pending_events(self) -> list[tuple[str, str]]:
        """(id, frame) of every event not acknowledged, oldest first, to keep on disk."""
        queued = [(e.key, e.frame) for e in self.queue if e.kind == "event"]
        return [*self.unacked.items(), *queued]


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
    ) -> None:
        self.url, self.token, self.on_inbound, self.backoff = url, token, on_inbound, backoff
        self.core = core or LinkCore()
        self.outbox = outbox or Outbox()
        self.on_acked = on_acked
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
            await socket.send(frame)
        self._socket = socket
        self.outbox.resend_unacked()
        self.connected.set()
        self.state, self.last_error = "up", ""
        log.info("link up: %s", self.url)
        reader = asyncio.create_task(self._read(socket), name="link-read")
        try:
            while not self._stop.is_set() and not reader.done():
                while self.outbox and not reader.done():
                    await socket.send(self.outbox.peek())
                    self.outbox.pop()
                self._wake.clear()
                waker = asyncio.create_task(self._wake.wait())
                await asyncio.wait({waker, reader}, return_when=asyncio.FIRST_COMPLETED)
                waker.cancel()
            if reader.done():
                reader.result()  # re-raise the reader's connection error
        finally:
            reader.cancel()

    async def _read(self, socket: websockets.ClientConnection) -> None:
        async for text in socket:
            item = self.core.receive(text)
            if isinstance(item, Inbound):
                self.on_inbound(item)
            elif isinstance(item, Acked):
                if item.refusal:
                    log.warning("event %s refused by the server: %s", item.frame_id, item.refusal)
                if self.outbox.ack(item.frame_id) and self.on_acked is not None:
                    self.on_acked()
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
