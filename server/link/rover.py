"""A rover daemon's side of the link: its down topics in, its commands and service calls out."""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable
from typing import Any

from server.link import protocol as p
from server.link.connection import LinkConnection, ack
from server.link.hub import Hub
from server.link.protocol import StatusLevel as Level
from server.link.runlink import RunLink
from server.link.senders import ONE_CONNECTION
from server.link.topics import (
    ESTOP_TOPIC,
    Direction,
    direction_of,
    priority_of,
    rover_may_subscribe,
)

# a rover resends an event it saw no acknowledgement for: ids remembered per rover
SEEN_EVENT_IDS = 1000
# topics one rover connection may advertise (cameras are the only open-ended kind)
MAX_ADVERTISED = 64


class RoverConnection(LinkConnection):
    """A rover daemon: publishes down topics, subscribes to its commands, serves services.

    An event (a durable publish) that carries an id is acknowledged with a `queued` status
    once stored; the same id published again (a resend after a reconnect) is acknowledged
    again and not stored twice.
    """

    def __init__(self, hub: Hub, send: Callable[[str | bytes], Any], *, rover_id: int) -> None:
        super().__init__(hub, send, hub.settings.link_rover_max_bytes)
        self.rover_id = rover_id
        seen = hub.rover_event_ids.setdefault(rover_id, OrderedDict())
        self.seen_events: OrderedDict[str, None] = seen
        self._idle_warned: set[str] = set()
        # what the rover said it publishes and serves (topic or service -> type), for rosapi
        self.advertised: dict[str, str] = {}
        self.services: dict[str, str] = {}
        settings = hub.settings
        # one connection's share: a rover holds one connection at a time (see `open`)
        self.limit_frames(
            settings.link_rover_frames_per_s,
            settings.link_rover_frame_burst,
            sender_share=ONE_CONNECTION,
        )
        self.flood_keys.append(f"rover:{rover_id}")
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
            self.services[op.service] = op.type
            self.hub.scheduler.flush(channel)
        elif isinstance(op, p.UnadvertiseService):
            unsubscribe = self.subscriptions.pop("srv:" + op.service, None)
            self.services.pop(op.service, None)
            if unsubscribe is not None:
                unsubscribe()
        elif isinstance(op, p.Advertise):
            if direction_of(op.topic) is not Direction.down:
                self.error(f"{op.topic} is not a topic a rover may publish", op.id)
            elif op.topic in self.advertised or len(self.advertised) < MAX_ADVERTISED:
                self.advertised[op.topic] = op.type
            else:
                self.error(f"advertise: at most {MAX_ADVERTISED} topics", op.id)
        elif isinstance(op, p.Unadvertise):
            self.advertised.pop(op.topic, None)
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
        priority = priority_of(op.topic)
        if priority.durable:
            refused = self.hub.quotas.allow_event(self.rover_id, len(op.raw))
            if refused is not None:
                self.error(f"rate limit: {refused}; this one was not stored", op.id)
                return
        run_id = await self.hub.active_run_of_rover(self.rover_id)
        if run_id is not None:
            self._idle_warned.clear()
            await self._send_down(await self.hub.ensure_run(run_id), op)
            return
        # a fixed yard camera drives no run: its pictures go to every run in its yard
        run_ids = await self.hub.yard_cameras.runs_for(self.rover_id, op.topic)
        for camera_run in run_ids:
            await self._send_down(await self.hub.ensure_run(camera_run), op)
        if run_ids:
            return
        # said once per topic while idle (a telemetry stream would repeat it for ever), and
        # always for an event, whose sender waits for an answer about it
        if op.id is not None or op.topic not in self._idle_warned:
            self._idle_warned.add(op.topic)
            self.status(Level.warning, "no active run: nobody receives this", op.id)

    async def _send_down(self, link: RunLink, op: p.Publish) -> None:
        priority = priority_of(op.topic)
        event_id = str(op.id) if priority.durable and op.id is not None else None
        if event_id is not None and event_id in self.seen_events:
            self.status(Level.info, "queued", op.id)  # a resend: stored already
            return
        raw = op.raw
        self.hub.bus.publish(f"live:{link.run_id}:{op.topic}", raw, not priority.durable)
        _item, stored = await self.hub.send(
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
        if event_id is not None:
            self.seen_events[event_id] = None
            if len(self.seen_events) > SEEN_EVENT_IDS:
                self.seen_events.popitem(last=False)
            ack(self, op.id, stored)

    async def _service_response(self, op: p.ServiceResponse) -> None:
        call = self.hub.take_call(str(op.id), self.rover_id) if op.id is not None else None
        if call is None:
            if op.id is not None and self.hub.answer_call_elsewhere(
                str(op.id), self.rover_id, op.values, op.result
            ):
                return  # another process may be waiting for it
            self.error("service_response: no call with this id is waiting", op.id)
            return
        await self.hub.reply_to_call(call, op.values, op.result, op.id)
