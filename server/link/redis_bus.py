"""The bus across processes: Redis pub/sub (`MARSYARD_BUS_URL=redis://host:port/db`).

Pub/sub rather than streams: the bus carries what the delay lines release *now* (telemetry,
commands that came due); what must survive a lost process is in the database already, and
a frame nobody receives is one the hub keeps waiting (store and forward), not one Redis
should keep. Measured in `bench/cluster.py`.

Each process subscribes in Redis only to the channels it has local receivers on, so a
camera stream goes only where someone watches it. Local receivers get a frame synchronously
(as with the in-process bus) and Redis carries it to the other processes, who skip their
own. `deliver` asks for a confirmation: PUBLISH says how many processes listen, each of them
answers whether a receiver there took the frame, and the first "took it" confirms; none
listening, all saying no, or no answer within `ack_timeout_s`, is a "no". A frame whose
confirmation was lost is delivered again later, under the same message id (the rover runs
an id at most once, and a process whose receivers took a frame under its key, the message
id, skips it when it comes again: a viewer sees it once).

`conn:` and `status:` channels have one receiver (one connection, its id unique across
processes): a frame taken here does not go to Redis.

On the wire a frame is `{kind} {node} {token} {key}\\n{frame}`: kind `t` (thinnable), `r`
(reliable) or `d` (reliable, confirm to `node` under `token`; `key`, or `-`, names the
message for a receiver that may see it again).
"""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import logging
import threading
import uuid
from collections import OrderedDict, deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from server.link.bus import Confirm, Handler, ReceiverListener

log = logging.getLogger(__name__)

PREFIX = "marsyard:"
PRESENCE = "marsyard!presence"
# frames waiting to go to Redis; past it (Redis is away) new ones are refused, not queued
MAX_OUTGOING = 100_000
BATCH = 512
SINGLE = ("conn:", "status:")  # one receiver, somewhere
# keys of the deliveries this process's receivers took lately: one coming again is skipped
# (a resend whose first confirmation was lost comes within `ack_timeout_s` and a few retries)
DELIVERED_KEYS = 20_000
STOP_WAIT_S = 2.0


@dataclass
class _Waiting:
    token: str
    confirm: Confirm
    listening: int = -1  # processes PUBLISH reached; -1 until known
    answered: int = 0
    timer: asyncio.TimerHandle | None = None


class RedisBus:
    # long: a "no" usually comes at once (nobody listening, or an answer), and a wait that
    # ends without an answer is a delivery tried again (a duplicate if it did arrive)
    def __init__(self, url: str, *, ack_timeout_s: float = 10.0) -> None:
        self.url = url
        self.ack_timeout_s = ack_timeout_s
        self.node = uuid.uuid4().hex[:12]
        self._ack_channel = f"marsyard!ack:{self.node}"
        self._handlers: dict[str, list[Handler]] = {}
        self._listeners: list[ReceiverListener] = []
        self._out: deque[tuple[str, bytes, str | None]] = deque()
        self._wake = asyncio.Event()
        self._tokens = itertools.count(1)
        self._waiting: dict[str, _Waiting] = {}
        self._delivered: OrderedDict[tuple[str, str], None] = OrderedDict()
        self._dirty: set[str] = set()  # channels whose Redis subscription may be out of date
        self._dirty_wake = asyncio.Event()
        self._subscribed: set[str] = set()
        self._tasks: list[asyncio.Task[None]] = []
        self._client: Any = None
        self._pubsub: Any = None
        self.refused = 0  # frames refused while Redis was away
        self._loop: asyncio.AbstractEventLoop | None = None
        self._thread = threading.get_ident()
        self._stopping = False

    # --- life -----------------------------------------------------------------------------

    async def start(self) -> None:
        try:
            from redis.asyncio import Redis
        except ImportError as exc:  # pragma: no cover - depends on the install
            raise RuntimeError(
                "MARSYARD_BUS_URL is a redis:// URL but the `redis` package is missing "
                "(pip install 'marsyard[redis]')"
            ) from exc
        self._loop = asyncio.get_running_loop()
        self._thread = threading.get_ident()
        self._client = Redis.from_url(self.url, decode_responses=False)
        await self._client.ping()  # a wrong URL fails the start, naming the cause
        self._pubsub = self._client.pubsub()
        await self._pubsub.subscribe(self._ack_channel, PRESENCE)
        for name, work in (
            ("bus-send", self._send_forever),
            ("bus-listen", self._listen_forever),
            ("bus-subscriptions", self._subscriptions_forever),
        ):
            task = asyncio.create_task(work(), name=name)
            task.add_done_callback(_watch)
            self._tasks.append(task)

    async def stop(self) -> None:
        # redis-py may swallow a cancellation inside a (un)subscribe, and the task then goes
        # on waiting for its next wake-up: each loop also ends when it sees `_stopping`,
        # woken here, and a task that still has not ended within STOP_WAIT_S is left behind
        # (logged) rather than holding the shutdown
        self._stopping = True
        self._wake.set()
        self._dirty_wake.set()
        for task in self._tasks:
            task.cancel()
        if self._tasks:
            _done, pending = await asyncio.wait(self._tasks, timeout=STOP_WAIT_S)
            for task in pending:
                log.warning("bus: %s did not stop within %.0f s", task.get_name(), STOP_WAIT_S)
        self._tasks.clear()
        for waiting in list(self._waiting.values()):
            self._resolve(waiting, False)
        self._waiting.clear()
        if self._pubsub is not None:
            with contextlib.suppress(Exception):
                await self._pubsub.aclose()
        if self._client is not None:
            with contextlib.suppress(Exception):
                await self._client.aclose()

    # --- the Bus calls --------------------------------------------------------------------

    def _hand(self, channel: str, frame: str, thin: bool) -> int:
        handlers = self._handlers.get(channel)
        if not handlers:
            return 0
        for handler in handlers:
            handler(frame, thin)
        return len(handlers)

    def publish(self, channel: str, frame: str, thin: bool = False) -> None:
        if threading.get_ident() != self._thread and self._loop is not None:
            # a worker thread (a sync background task): onto the bus's loop
            self._loop.call_soon_threadsafe(self.publish, channel, frame, thin)
            return
        if self._hand(channel, frame, thin) and channel.startswith(SINGLE):
            return
        self._enqueue(channel, "t" if thin else "r", "-", frame)

    def deliver(self, channel: str, frame: str, confirm: Confirm, key: str | None = None) -> None:
        if key is not None and (" " in key or "\n" in key or not key):
            raise ValueError(f"a delivery key has no spaces or newlines: {key!r}")
        if key is not None and (channel, key) in self._delivered:
            confirm(True)  # taken here before
            return
        took = self._hand(channel, frame, False)
        if took:  # confirmed here; the other processes' receivers get it too
            if key is not None:
                self._remember(channel, key)
            if not channel.startswith(SINGLE):
                self._enqueue(channel, "r", "-", frame, key)
            confirm(True)
            return
        token = str(next(self._tokens))
        waiting = self._waiting[token] = _Waiting(token, confirm)
        if not self._enqueue(channel, "d", token, frame, key):
            self._resolve(waiting, False)

    def _remember(self, channel: str, key: str) -> None:
        self._delivered[(channel, key)] = None
        if len(self._delivered) > DELIVERED_KEYS:
            self._delivered.popitem(last=False)

    def subscribe(self, channel: str, handler: Handler) -> Callable[[], None]:
        self._handlers[channel] = [*self._handlers.get(channel, ()), handler]
        self._mark_dirty(channel)

        def unsubscribe() -> None:
            handlers = [h for h in self._handlers.get(channel, ()) if h is not handler]
            if handlers:
                self._handlers[channel] = handlers
            else:
                self._handlers.pop(channel, None)
                self._mark_dirty(channel)

        return unsubscribe

    def receivers(self, channel: str) -> int:
        return len(self._handlers.get(channel, ()))

    def may_have_receivers(self, channel: str) -> bool:
        return True  # another process may hold some: PUBLISH to nobody is cheap

    def on_receiver(self, listener: ReceiverListener) -> Callable[[], None]:
        self._listeners.append(listener)
        return lambda: self._listeners.remove(listener)

    # --- sending --------------------------------------------------------------------------

    def _enqueue(
        self, channel: str, kind: str, token: str, frame: str, key: str | None = None
    ) -> bool:
        if len(self._out) >= MAX_OUTGOING:
            self.refused += 1
            if self.refused % 10_000 == 1:
                log.warning("bus: Redis is not keeping up, %d frames refused", self.refused)
            return False
        data = f"{kind} {self.node} {token} {key or '-'}\n{frame}".encode()
        self._out.append((PREFIX + channel, data, token if kind == "d" else None))
        self._wake.set()
        return True

    async def _send_forever(self) -> None:
        out = self._out
        while not self._stopping:
            if not out:
                self._wake.clear()
                await self._wake.wait()
                continue
            batch = [out.popleft() for _ in range(min(BATCH, len(out)))]
            try:
                pipe = self._client.pipeline(transaction=False)
                for channel, data, _token in batch:
                    pipe.publish(channel, data)
                counts = await pipe.execute()
            except Exception:  # Redis is away: these frames are lost, deliveries say no
                log.exception("bus: publishing to Redis failed")
                for _channel, _data, token in batch:
                    if token is not None:
                        self._answer(token, None)
                await asyncio.sleep(0.5)
                continue
            for (channel, _data, token), count in zip(batch, counts, strict=True):
                if token is not None:
                    # this process never answers its own frames (it skips them)
                    own = channel[len(PREFIX) :] in self._subscribed
                    self._reached(token, int(count) - own)

    def _reached(self, token: str, listening: int) -> None:
        waiting = self._waiting.get(token)
        if waiting is None:
            return
        waiting.listening = listening
        if listening <= waiting.answered:
            self._resolve(waiting, False)
            return
        loop = asyncio.get_running_loop()
        waiting.timer = loop.call_later(self.ack_timeout_s, self._answer, token, None)

    def _answer(self, token: str, took: bool | None) -> None:
        """A process answered (None: the wait is over without an answer)."""
        waiting = self._waiting.get(token)
        if waiting is None:
            return
        if took:
            self._resolve(waiting, True)
            return
        waiting.answered += 1
        if took is None or 0 <= waiting.listening <= waiting.answered:
            self._resolve(waiting, False)

    def _resolve(self, waiting: _Waiting, took: bool) -> None:
        if self._waiting.pop(waiting.token, None) is None:
            return
        if waiting.timer is not None:
            waiting.timer.cancel()
        try:
            waiting.confirm(took)
        except Exception:
            log.exception("bus: a delivery's confirmation failed")

    # --- receiving ------------------------------------------------------------------------

    async def _listen_forever(self) -> None:
        while not self._stopping:
            try:
                message = await self._pubsub.get_message(timeout=1.0)
            except asyncio.CancelledError:
                raise
            except Exception:  # the connection dropped: redis-py reconnects and resubscribes
                log.exception("bus: reading from Redis failed")
                await asyncio.sleep(0.5)
                continue
            if message is None:
                continue
            try:
                self._received(message)
            except Exception:
                log.exception("bus: a received frame could not be handled")

    def _received(self, message: dict[str, Any]) -> None:
        channel = message["channel"].decode()
        kind = message["type"]
        if kind == b"subscribe" or kind == "subscribe":
            if channel.startswith(PREFIX):  # a receiver is here now: tell the others
                name = channel[len(PREFIX) :]
                self._out.append((PRESENCE, f"{self.node} {name}".encode(), None))
                self._wake.set()
            return
        if kind not in (b"message", "message"):
            return
        data: bytes = message["data"]
        if channel == self._ack_channel:
            token, _, took = data.decode().partition(" ")
            self._answer(token, took == "1")
            return
        if channel == PRESENCE:
            node, _, name = data.decode().partition(" ")
            if node != self.node:
                for listener in list(self._listeners):
                    listener(name)
            return
        header, _, body = data.partition(b"\n")
        frame_kind, node, token, key = header.decode().split(" ")
        if node == self.node:
            return
        name = channel[len(PREFIX) :]
        if key != "-" and (name, key) in self._delivered:
            handed = 1  # a delivery again (its confirmation was lost): taken here before
        else:
            handed = self._hand(name, body.decode(), frame_kind == "t")
            if handed and key != "-":
                self._remember(name, key)
        if frame_kind == "d":
            reply = f"{token} {1 if handed else 0}".encode()
            self._out.append((f"marsyard!ack:{node}", reply, None))
            self._wake.set()

    # --- subscriptions --------------------------------------------------------------------

    def _mark_dirty(self, channel: str) -> None:
        self._dirty.add(channel)
        self._dirty_wake.set()

    async def _subscriptions_forever(self) -> None:
        while not self._stopping:
            if not self._dirty:
                self._dirty_wake.clear()
                await self._dirty_wake.wait()
                continue
            dirty, self._dirty = self._dirty, set()
            wanted = [c for c in dirty if c in self._handlers and c not in self._subscribed]
            unwanted = [c for c in dirty if c not in self._handlers and c in self._subscribed]
            try:
                if wanted:
                    await self._pubsub.subscribe(*(PREFIX + c for c in wanted))
                    self._subscribed.update(wanted)
                if unwanted:
                    await self._pubsub.unsubscribe(*(PREFIX + c for c in unwanted))
                    self._subscribed.difference_update(unwanted)
            except Exception:  # try again shortly
                log.exception("bus: changing Redis subscriptions failed")
                self._dirty.update(dirty)
                await asyncio.sleep(0.5)


def _watch(task: asyncio.Task[None]) -> None:
    if not task.cancelled() and task.exception() is not None:
        log.error("bus task %s died", task.get_name(), exc_info=task.exception())
