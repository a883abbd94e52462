"""The two kinds of link connection, as rosbridge peers: a run's viewer and a rover.

Each turns parsed ops into hub calls and answers problems with a `status` frame carrying the
offending frame's id (if the client asked for statuses with `set_level`); nothing here closes a
healthy connection. The websocket itself is a thin shell (see `router.py`): it feeds frame text
to `handle` and drains `outbox` to the socket.
"""

from __future__ import annotations

import asyncio
import itertools
import time
from collections.abc import Callable
from typing import Any

from rover_agent.msgs import MessageError, parse_topic_message
from server.link import protocol as p
from server.link.hub import Hub, PendingCall, RunLink
from server.link.outbox import Outbox
from server.link.protocol import StatusLevel as Level
from server.link.topics import (
    ESTOP_TOPIC,
    LINK_TOPIC,
    LINK_TYPE,
    PLAYED_UP_TOPICS,
    SEND_SCRIPT_SERVICE,
    TOPIC_RULES,
    Direction,
    direction_of,
    priority_of,
    rover_may_subscribe,
    up_channel,
    viewer_may_subscribe,
)
from server.runs.models import RunStatus
from server.runs.service import RunAccess

_ids = itertools.count(1)


class LinkConnection:
    """What both peers share: protocol state, outbox, subscriptions, status replies."""

    def __init__(self, hub: Hub, send: Callable[[str], Any], max_bytes: int) -> None:
        settings = hub.settings
        self.hub = hub
        self.max_bytes = max_bytes
        self.state = p.ProtocolState()
        self.outbox = Outbox(
            send, reliable_max=settings.link_reliable_queue, thin_max=settings.link_thin_queue
        )
        self.conn_id = next(_ids)
        self.channel = f"conn:{self.conn_id}"
        self.subscriptions: dict[str, Callable[[], None]] = {}
        self._own = hub.bus.subscribe(self.channel, self._put)
        # statuses the hub reports later (expiry): filtered by this client's level
        self._own_status = hub.bus.subscribe(f"status:{self.conn_id}", self._put_status)
        # set when the server ends the connection: (websocket close code, reason)
        self.kicked: tuple[int, str] | None = None

    def kick(self, code: int, reason: str) -> None:
        """End the connection from the server side (the shell closes the socket)."""
        self.kicked = (code, reason)
        self.outbox.close()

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

    async def handle(self, text: str | bytes) -> None:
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
        await self.dispatch(op)

    async def dispatch(self, op: p.Op) -> None:
        raise NotImplementedError

    def subscribe_channel(
        self, key: str, channel: str, throttle_ms: int = 0, queue_length: int = 0
    ) -> None:
        previous = self.subscriptions.pop(key, None)
        if previous is not None:
            previous()
        self.subscriptions[key] = self.hub.bus.subscribe(
            channel, self._handler(key, throttle_ms, queue_length)
        )

    def _handler(
        self, key: str, throttle_ms: int, queue_length: int
    ) -> Callable[[str, bool], None]:
        outbox = self.outbox
        thin_max = queue_length or None
        if throttle_ms <= 0:

            def put(frame: str, thin: bool) -> None:
                outbox.put(frame, key if thin else None, thin_max)

            return put
        interval = throttle_ms / 1000.0
        last = [0.0]
        pending: list[str | None] = [None]

        def flush_pending() -> None:
            frame = pending[0]
            if frame is not None:
                pending[0] = None
                last[0] = time.monotonic()
                outbox.put(frame, key, thin_max)

        def throttled(frame: str, thin: bool) -> None:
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


def _ack(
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


def rosapi_reply(op: p.CallService) -> str:
    """The few rosapi services roslibpy clients ask a rosbridge server, answered at once."""
    if op.service == "/rosapi/topics":
        topics = [
            (LINK_TOPIC, LINK_TYPE),
            *((rule.pattern.pattern.strip("^$"), rule.type) for rule in TOPIC_RULES),
        ]
        values = {"topics": [t for t, _ in topics], "types": [k for _, k in topics]}
        return p.encode_service_response(op.service, values, True, op.id)
    if op.service == "/rosapi/get_time":
        now = time.time()
        stamp = {"secs": int(now), "nsecs": int((now % 1) * 1e9)}
        return p.encode_service_response(op.service, {"time": stamp}, True, op.id)
    return p.encode_service_response(op.service, {"error": "not available here"}, False, op.id)


class ViewerConnection(LinkConnection):
    """A student's (or teacher's, or observer's) view of a run's rover through its delay lines."""

    def __init__(
        self,
        hub: Hub,
        send: Callable[[str], Any],
        *,
        link: RunLink,
        user_id: int,
        access: RunAccess,
        undelayed: bool = False,
    ) -> None:
        super().__init__(hub, send, hub.settings.link_browser_max_bytes)
        self.link = link
        self.user_id = user_id
        self.access = access
        self.undelayed = undelayed
        settings = hub.settings
        self.limiter = p.RateLimiter(settings.link_commands_per_s, settings.link_command_burst)

    async def dispatch(self, op: p.Op) -> None:
        if isinstance(op, p.Subscribe):
            self._subscribe(op)
        elif isinstance(op, p.Advertise):
            self._check_may_publish(op.topic, op.id)
        elif isinstance(op, p.Unadvertise):
            return
        elif isinstance(op, p.Publish):
            await self._publish(op)
        elif isinstance(op, p.CallService):
            await self._call(op)
        else:
            self.error(f"a viewer may not send {type(op).__name__}", op.id)

    def _subscribe(self, op: p.Subscribe) -> None:
        if not viewer_may_subscribe(op.topic):
            self.error(f"subscribe: {op.topic} is not a topic the rover sends", op.id)
            return
        run_id = self.link.run_id
        if op.topic == LINK_TOPIC:
            self.subscribe_channel(op.topic, f"run:{run_id}:{LINK_TOPIC}")
            self.outbox.put(self.hub.link_frame(run_id))
            self.hub.watch(run_id)
            return
        kind = "live" if self.undelayed else "run"
        self.subscribe_channel(
            op.topic, f"{kind}:{run_id}:{op.topic}", op.throttle_rate_ms, op.queue_length
        )
        if self.undelayed:
            return
        latest = self.hub.latest(run_id).get(op.topic)
        if latest is not None:
            self.outbox.put(latest, op.topic)
        self.hub.scheduler.flush(f"run:{run_id}:{op.topic}")

    def _check_may_publish(self, topic: str, frame_id: p.Id) -> bool:
        self.link = self.hub.cached_run(self.link.run_id) or self.link
        if self.access is RunAccess.observer:
            self.error("observers may not publish", frame_id)
            return False
        if direction_of(topic) is not Direction.up:
            self.error(
                f"{topic} is not a topic you may publish (only commands to the rover)", frame_id
            )
            return False
        if self.link.status is not RunStatus.active:
            self.error(f"the run is {self.link.status.value}: nothing more goes up", frame_id)
            return False
        return True

    def _allowed_now(self, frame_id: p.Id) -> bool:
        if not self.limiter.allow(time.monotonic()):
            self.error("rate limit: too many commands, this one was not sent", frame_id)
            return False
        return True

    async def _publish(self, op: p.Publish) -> None:
        if not self._check_may_publish(op.topic, op.id) or not self._allowed_now(op.id):
            return
        if self.link.rover_id is None:
            if op.topic not in PLAYED_UP_TOPICS:
                self.error("this run has no rover", op.id)
                return
        else:
            try:
                parse_topic_message(op.topic, op.msg)
            except (MessageError, KeyError) as exc:
                self.error(f"publish: {exc}", op.id)
                return
        await self.send_up(op.topic, op.msg, op.id, len(op.raw))

    async def send_up(self, topic: str, msg: dict[str, Any], frame_id: p.Id, size: int) -> None:
        item, future = self.hub.submit(
            self.link,
            Direction.up,
            topic=topic,
            op="publish",
            priority=priority_of(topic),
            channel=up_channel(self.link.rover_id, self.link.run_id, topic),
            build=lambda message_id: p.encode_publish(topic, msg, message_id),
            size_bytes=size,
            client_id=frame_id,
            user_id=self.user_id,
            reply_to=self.channel,
        )
        if item.due is not None:  # an expired one is reported by the hub once stored
            _ack(self, frame_id, future, message_id=item.message_id, due=item.due)

    async def _call(self, op: p.CallService) -> None:
        if op.service == SEND_SCRIPT_SERVICE:
            await self._send_script(op)
            return
        if op.service.startswith("/rosapi/"):
            self.outbox.put(rosapi_reply(op))
            return
        if self.access is RunAccess.observer:
            self.error("observers may not call the rover's services", op.id)
            return
        if self.link.status is not RunStatus.active or self.link.rover_id is None:
            self.error("the run is not active", op.id)
            return
        if not self._allowed_now(op.id):
            return
        args, service = op.args, op.service
        item, _stored = self.hub.submit(
            self.link,
            Direction.up,
            topic=service,
            op="call_service",
            priority=priority_of(service),
            channel=f"rover:{self.link.rover_id}:srv:{service}",
            build=lambda message_id: p.encode_call_service(service, args, message_id),
            size_bytes=len(str(args)),
            client_id=op.id,
            user_id=self.user_id,
            reply_to=self.channel,
        )
        if item.due is None:  # reported by the hub once stored
            return
        self.hub.remember_call(
            item.message_id, PendingCall(self.link.run_id, self.channel, op.id, service)
        )

    async def _send_script(self, op: p.CallService) -> None:
        """The server's own service: validate and queue a script, answer at once."""
        from server.link import service as link_service

        if self.access is RunAccess.observer or self.link.status is not RunStatus.active:
            reply = p.encode_service_response(
                op.service, {"error": "you may not send scripts on this run"}, False, op.id
            )
            self.outbox.put(reply)
            return
        text = op.args.get("text") if isinstance(op.args, dict) else None
        if not isinstance(text, str):
            self.outbox.put(
                p.encode_service_response(
                    op.service, {"error": "args.text is missing"}, False, op.id
                )
            )
            return
        try:
            accepted = await link_service.queue_script(self.hub, self.link, self.user_id, text)
        except link_service.ScriptRefused as exc:
            values: dict[str, Any] = {"issues": exc.issues}
            self.outbox.put(p.encode_service_response(op.service, values, False, op.id))
            return
        self.outbox.put(p.encode_service_response(op.service, accepted, True, op.id))


class RoverConnection(LinkConnection):
    """A rover daemon: publishes down topics, subscribes to its commands, serves services."""

    def __init__(self, hub: Hub, send: Callable[[str], Any], *, rover_id: int) -> None:
        super().__init__(hub, send, hub.settings.link_rover_max_bytes)
        self.rover_id = rover_id
        # the emergency stop reaches the rover whatever it subscribed to
        self.subscribe_channel("\0estop", f"rover:{rover_id}:estop")

    def open(self) -> None:
        previous = self.hub.rovers.get(self.rover_id)
        self.hub.rovers[self.rover_id] = self
        if previous is not None and previous is not self:
            previous.kick(4000, "replaced by a newer connection of this rover")
        self.hub.scheduler.flush(f"rover:{self.rover_id}:estop")

    def close(self) -> None:
        if self.hub.rovers.get(self.rover_id) is self:
            del self.hub.rovers[self.rover_id]
        super().close()

    async def _run(self, frame_id: p.Id) -> RunLink | None:
        run_id = await self.hub.active_run_of_rover(self.rover_id)
        if run_id is None:
            self.status(Level.warning, "no active run: nobody receives this", frame_id)
            return None
        return await self.hub.ensure_run(run_id)

    async def dispatch(self, op: p.Op) -> None:
        if isinstance(op, p.Subscribe):
            if not rover_may_subscribe(op.topic):
                self.error(f"subscribe: {op.topic} is not a command topic", op.id)
                return
            channel = f"rover:{self.rover_id}:{op.topic}"
            if op.topic == ESTOP_TOPIC:
                return  # always subscribed
            self.subscribe_channel(op.topic, channel)
            self.hub.scheduler.flush(channel)
        elif isinstance(op, p.AdvertiseService):
            channel = f"rover:{self.rover_id}:srv:{op.service}"
            self.subscribe_channel("srv:" + op.service, channel)
            self.hub.scheduler.flush(channel)
        elif isinstance(op, p.UnadvertiseService):
            unsubscribe = self.subscriptions.pop("srv:" + op.service, None)
            if unsubscribe is not None:
                unsubscribe()
        elif isinstance(op, p.Advertise):
            if direction_of(op.topic) is not Direction.down:
                self.error(f"{op.topic} is not a topic a rover may publish", op.id)
        elif isinstance(op, p.Unadvertise):
            return
        elif isinstance(op, p.Publish):
            await self._publish(op)
        elif isinstance(op, p.ServiceResponse):
            await self._service_response(op)
        else:
            self.error(f"a rover may not send {type(op).__name__}", op.id)

    async def _publish(self, op: p.Publish) -> None:
        if direction_of(op.topic) is not Direction.down:
            self.error(f"{op.topic} is not a topic a rover may publish", op.id)
            return
        link = await self._run(op.id)
        if link is None:
            return
        priority = priority_of(op.topic)
        raw = op.raw
        self.hub.bus.publish(f"live:{link.run_id}:{op.topic}", raw, not priority.durable)
        self.hub.submit(
            link,
            Direction.down,
            topic=op.topic,
            op="publish",
            priority=priority,
            channel=f"run:{link.run_id}:{op.topic}",
            # telemetry goes on as it came (no second encoding); events get their line id
            build=(lambda _id: raw)
            if not priority.durable
            else (lambda message_id: p.encode_publish(op.topic, op.msg, message_id)),
            size_bytes=len(raw),
            client_id=op.id,
            reply_to=self.channel,
        )

    async def _service_response(self, op: p.ServiceResponse) -> None:
        call = self.hub.calls.pop(str(op.id), None) if op.id is not None else None
        if call is None:
            self.error("service_response: no call with this id is waiting", op.id)
            return
        link = await self.hub.ensure_run(call.run_id)
        values, result, client_id, service = op.values, op.result, call.client_id, call.service
        self.hub.submit(
            link,
            Direction.down,
            topic=service,
            op="service_response",
            priority=priority_of("/marsyard/events"),
            channel=call.reply_to,
            build=lambda _id: p.encode_service_response(service, values, result, client_id),
            size_bytes=len(str(values)),
            client_id=op.id,
        )
