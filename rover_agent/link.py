"""The rover's side of the link: a rosbridge v2 core that does no I/O, and a websocket shell.

`LinkCore` turns the server's frames into typed `Inbound` commands (validated with
`rover_agent.msgs`) and builds the frames the rover sends: `hello()` on every (re)connect
(advertise the down topics, subscribe to the command topics), `publish(topic, msg)`.
`Outbox` buffers frames while the link is down: bounded, the oldest telemetry is dropped first,
events never. `LinkClient` is the thin `websockets` shell: it reconnects with exponential
backoff, sends the outbox in order and hands every inbound command to a callback.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import websockets

from rover_agent.msgs import ESTOP_TOPIC, MessageError, RosMessage, topic_spec

log = logging.getLogger(__name__)

COMMAND_TOPICS = ("/cmd_vel", "/marsyard/script")
DOWN_TOPICS = ("/odom", "/marsyard/events", "/marsyard/status")


@dataclass(frozen=True)
class Inbound:
    """A command from Earth: its topic, validated message and the frame's id ("" if none)."""

    topic: str
    message: RosMessage
    frame_id: str


@dataclass(frozen=True)
class Problem:
    """A frame the core could not use, and why (logged, never fatal)."""

    text: str


def _frame(**fields: Any) -> str:
    return json.dumps(fields, separators=(",", ":"))


class LinkCore:
    """rosbridge frames in, `Inbound` / `Problem` out; frames to send built here too."""

    def hello(self) -> list[str]:
        """The frames to send after every connect: advertise down topics, subscribe commands."""
        frames = []
        for topic in DOWN_TOPICS:
            spec = topic_spec(topic)
            assert spec is not None
            frames.append(_frame(op="advertise", id=f"adv:{topic}", topic=topic, type=spec.type))
        for topic in COMMAND_TOPICS:
            spec = topic_spec(topic)
            assert spec is not None
            frames.append(_frame(op="subscribe", id=f"sub:{topic}", topic=topic, type=spec.type))
        return frames

    def publish(self, topic: str, msg: dict[str, Any]) -> str:
        return _frame(op="publish", topic=topic, msg=msg)

    def receive(self, text: str | bytes) -> Inbound | Problem | None:
        """One frame from the server: a command, a problem, or None (nothing to act on)."""
        try:
            frame = json.loads(text)
        except ValueError:
            return Problem("frame is not JSON")
        if not isinstance(frame, dict):
            return Problem("frame is not a JSON object")
        op = frame.get("op")
        if op == "status":
            return Problem(f"server status {frame.get('level')}: {frame.get('msg')}")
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


class Outbox:
    """Frames waiting to be sent, in order; over `max_telemetry`, the oldest telemetry goes."""

    def __init__(self, max_telemetry: int = 100) -> None:
        self.max_telemetry = max_telemetry
        self.frames: deque[tuple[bool, str]] = deque()  # (durable, frame)
        self.dropped = 0
        self._telemetry = 0

    def __len__(self) -> int:
        return len(self.frames)

    def put(self, frame: str, durable: bool) -> None:
        self.frames.append((durable, frame))
        if durable:
            return
        self._telemetry += 1
        if self._telemetry > self.max_telemetry:
            oldest = next(i for i, (kept, _) in enumerate(self.frames) if not kept)
            del self.frames[oldest]
            self._telemetry -= 1
            self.dropped += 1

    def peek(self) -> str:
        return self.frames[0][1]

    def pop(self) -> None:
        durable, _ = self.frames.popleft()
        if not durable:
            self._telemetry -= 1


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
    """The websocket shell around `LinkCore`: reconnects, sends the outbox, reads commands."""

    def __init__(
        self,
        url: str,
        token: str,
        on_inbound: Callable[[Inbound], None],
        backoff: Backoff = Backoff(),
        outbox: Outbox | None = None,
    ) -> None:
        self.url, self.token, self.on_inbound, self.backoff = url, token, on_inbound, backoff
        self.core = LinkCore()
        self.outbox = outbox or Outbox()
        self.connected = asyncio.Event()
        self._wake = asyncio.Event()
        self._stop = asyncio.Event()
        self._socket: websockets.ClientConnection | None = None

    def publish(self, topic: str, msg: dict[str, Any], durable: bool) -> None:
        self.outbox.put(self.core.publish(topic, msg), durable)
        self._wake.set()

    async def run(self) -> None:
        """Connect, and reconnect with backoff, until `close()`."""
        attempt = 0
        while not self._stop.is_set():
            try:
                async with websockets.connect(
                    self.url,
                    additional_headers={"Authorization": f"Bearer {self.token}"},
                    compression=None,
                    open_timeout=10,
                ) as socket:
                    attempt = 0
                    await self._session(socket)
            except (OSError, TimeoutError, websockets.exceptions.WebSocketException) as error:
                log.warning("link down (%s); retrying", error)
            finally:
                self._socket = None
                self.connected.clear()
            if self._stop.is_set():
                break
            delay = self.backoff.delay(attempt)
            attempt += 1
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(self._stop.wait(), delay)

    async def _session(self, socket: websockets.ClientConnection) -> None:
        for frame in self.core.hello():
            await socket.send(frame)
        self._socket = socket
        self.connected.set()
        log.info("link up: %s", self.url)
        reader = asyncio.create_task(self._read(socket))
        try:
            while not self._stop.is_set() and not reader.done():
                while self.outbox:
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
            elif isinstance(item, Problem):
                log.warning("%s", item.text)

    async def flush(self, timeout_s: float) -> bool:
        """Wait until the outbox is sent (True) or `timeout_s` passes (False)."""
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout_s
        while self.outbox and loop.time() < deadline:
            self._wake.set()
            await asyncio.sleep(0.02)
        return not self.outbox

    async def close(self) -> None:
        self._stop.set()
        self._wake.set()
        if self._socket is not None:
            await self._socket.close()
