"""A run's viewer: a student's, teacher's or observer's rosbridge view through the delay lines."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from pydantic import ValidationError

from rover_agent.msgs import MessageError, parse_topic_message
from server.core.security import new_token
from server.link import protocol as p
from server.link import rosapi
from server.link.connection import LinkConnection, ack
from server.link.encodings import Compression, Failure, subscriber_encoding
from server.link.hub import Hub
from server.link.runlink import PendingCall, RunLink
from server.link.schemas import ScriptSubmit
from server.link.topics import (
    LINK_TOPIC,
    PLAYED_UP_TOPICS,
    SEND_SCRIPT_SERVICE,
    TEACHER_ONLY_TOPICS,
    Direction,
    direction_of,
    priority_of,
    up_channel,
    viewer_may_subscribe,
)
from server.runs.models import RunStatus
from server.runs.service import RunAccess


class ViewerConnection(LinkConnection):
    """A student's (or teacher's, or observer's) view of a run's rover through its delay lines."""

    def __init__(
        self,
        hub: Hub,
        send: Callable[[str | bytes], Any],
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
        self.limit_frames(settings.link_viewer_frames_per_s, settings.link_viewer_frame_burst)
        self.flood_keys.append(f"user:{user_id}")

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
        run_id = self.link.run_id
        if op.topic == rosapi.ROSOUT_TOPIC:  # listed as rosbridge lists it; nothing on it yet
            self.subscribe_channel(op.topic, f"run:{run_id}:{op.topic}")
            return
        if not viewer_may_subscribe(op.topic):
            self.error(f"subscribe: {op.topic} is not a topic the rover sends", op.id)
            return
        if op.topic in TEACHER_ONLY_TOPICS and self.access is not RunAccess.teacher:
            self.error(f"subscribe: {op.topic} is for the run's teachers only", op.id)
            return
        kind = "live" if self.undelayed and op.topic != LINK_TOPIC else "run"
        channel = f"{kind}:{run_id}:{op.topic}"
        encode = self._encoding(op, channel)
        if op.topic == LINK_TOPIC:
            self.subscribe_channel(op.topic, channel, encode=encode)
            frame = self.hub.link_frame(run_id)
            self.outbox.put(encode(frame) if encode else frame)
            self.hub.watch(run_id)
            return
        self.subscribe_channel(op.topic, channel, op.throttle_rate_ms, op.queue_length, encode)
        if self.undelayed:
            return
        latest = self.hub.latest(run_id).get(op.topic)
        if latest is not None:
            self.outbox.put(encode(latest) if encode else latest, op.topic)
        self.hub.scheduler.flush(channel)

    def _encoding(self, op: p.Subscribe, channel: str) -> Callable[[str], str | bytes] | None:
        """The subscription's form (`compression`); a frame that cannot take it comes as
        JSON, and the client hears why once (a status warning)."""
        form = Compression(op.compression)
        if form is Compression.none:
            return None
        ros_type = rosapi.topic_type(self.hub, self.link, op.topic)
        warned: list[bool] = []

        def failed(problem: Failure) -> None:
            if not warned:
                warned.append(True)
                self.status(
                    p.StatusLevel.warning,
                    f"{op.topic} comes as JSON, not {form.value}: {problem}",
                    op.id,
                )

        return subscriber_encoding(self.hub.encoder, channel, ros_type, form, failed)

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
        # past the person's or the run's limits: refused before the message is validated and
        # encoded (ten sockets of one person spend a look-up a frame, not a parse)
        refused = self.hub.quotas.refusal(self.user_id, self.link.run_id, len(op.raw))
        if refused is not None:
            self.error(refused, op.id)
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
        item, future = await self.hub.send(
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
            ack(self, frame_id, future, message_id=item.message_id, due=item.due)

    async def _call(self, op: p.CallService) -> None:
        if op.service == SEND_SCRIPT_SERVICE:
            await self._send_script(op)
            return
        if op.service.startswith("/rosapi/"):
            teacher = self.access is RunAccess.teacher
            hidden = frozenset() if teacher else TEACHER_ONLY_TOPICS
            graph = rosapi.run_graph(self.hub, self.link, hidden)
            self.outbox.put(rosapi.answer(op, graph, time.time()))
            return
        if self.access is RunAccess.observer:
            self.error("observers may not call the rover's services", op.id)
            return
        if self.link.status is not RunStatus.active or self.link.rover_id is None:
            self.error("the run is not active", op.id)
            return
        if not self._allowed_now(op.id):
            return
        if self.hub.pending_calls(self.link.run_id) >= self.hub.settings.link_run_pending_calls:
            self.error("too many service calls of this run wait for the rover's reply", op.id)
            return
        args, service = op.args, op.service
        # the rover answers this id: unguessable, so that no other rover can answer for it
        nonce = new_token(12)
        item, _stored = await self.hub.send(
            self.link,
            Direction.up,
            topic=service,
            op="call_service",
            priority=priority_of(service),
            channel=f"rover:{self.link.rover_id}:srv:{service}",
            build=lambda message_id: p.encode_call_service(service, args, f"{message_id}.{nonce}"),
            size_bytes=len(str(args)),
            client_id=op.id,
            user_id=self.user_id,
            reply_to=self.channel,
        )
        if item.due is None:  # reported by the hub once stored
            return
        self.hub.remember_call(
            f"{item.message_id}.{nonce}",
            PendingCall(self.link.run_id, self.channel, op.id, service, self.link.rover_id),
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
            submitted = ScriptSubmit.model_validate(op.args)
        except ValidationError as exc:
            problems = "; ".join(
                f"args.{'.'.join(map(str, e['loc']))}: {e['msg']}" for e in exc.errors()
            )
            self.outbox.put(
                p.encode_service_response(op.service, {"error": problems}, False, op.id)
            )
            return
        try:
            accepted = await link_service.queue_script(
                self.hub,
                self.link,
                self.user_id,
                text,
                priority=submitted.priority,
                preempt=submitted.preempt,
            )
        except link_service.ScriptRefused as exc:
            values: dict[str, Any] = {"issues": exc.issues}
            self.outbox.put(p.encode_service_response(op.service, values, False, op.id))
            return
        self.outbox.put(p.encode_service_response(op.service, accepted, True, op.id))
