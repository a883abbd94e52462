"""A server-side component as the "rover" of a run that has none (the teamsim kind).

`VirtualRover(hub, run_id)` does for such a run what a rover's connection does for its run:
`publish(topic, msg)` puts a down topic on the run's downlink (viewers get it after the
downlink delay, through its windows; telemetry thinnable, events durable), and the teacher's
undelayed view gets it at once; `subscribe(topic, handler)` receives what viewers publish on
an up topic once it has crossed the uplink (store and forward: what fell due while nobody
listened is delivered on subscribing). Up messages of a run without a rover are delivered on
the bus channel `topics.up_channel(None, run_id, topic)`.
"""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Callable
from typing import Any

import orjson

from server.link.hub import Hub
from server.link.protocol import encode_publish
from server.link.topics import Direction, priority_of, up_channel

log = logging.getLogger(__name__)

# (msg, message id of the line) of one delivered up message
UpHandler = Callable[[Any, str], None]


class VirtualRover:
    def __init__(self, hub: Hub, run_id: int) -> None:
        self.hub = hub
        self.run_id = run_id
        self._unsubscribe: list[Callable[[], None]] = []

    async def open(self) -> None:
        """Make sure the run's lines exist (resumed from the table after a restart)."""
        await self.hub.ensure_run(self.run_id, refresh=True)

    def publish(self, topic: str, msg: dict[str, Any]) -> asyncio.Future[None] | None:
        """Onto the downlink; for a durable topic, the future of its commit."""
        link = self.hub.cached_run(self.run_id)
        if link is None:
            raise LookupError(f"run {self.run_id} is not open on the link")
        priority = priority_of(topic)
        raw = encode_publish(topic, msg)
        self.hub.bus.publish(f"live:{self.run_id}:{topic}", raw, not priority.durable)
        _item, future = self.hub.submit(
            link,
            Direction.down,
            topic=topic,
            op="publish",
            priority=priority,
            channel=f"run:{self.run_id}:{topic}",
            build=(lambda _id: raw)
            if not priority.durable
            else (lambda message_id: encode_publish(topic, msg, message_id)),
            size_bytes=len(raw),
        )
        if future is not None:
            future.add_done_callback(self._report_failed_commit)
        return future

    def subscribe(self, topic: str, handler: UpHandler) -> None:
        channel = up_channel(None, self.run_id, topic)

        def deliver(frame: str, _thin: bool) -> None:
            try:
                body = orjson.loads(frame)
            except orjson.JSONDecodeError:
                log.warning("run %s: an up frame that is not JSON on %s", self.run_id, topic)
                return
            try:
                handler(body.get("msg"), str(body.get("id", "")))
            except Exception:  # the line counts it delivered; the player logs its own bug
                log.exception("run %s: handling %s failed", self.run_id, topic)

        self._unsubscribe.append(self.hub.bus.subscribe(channel, deliver))
        self.hub.scheduler.flush(channel)

    def close(self) -> None:
        for unsubscribe in self._unsubscribe:
            unsubscribe()
        self._unsubscribe.clear()

    def _report_failed_commit(self, future: asyncio.Future[None]) -> None:
        if not future.cancelled() and future.exception() is not None:
            log.error("run %s: an event was not stored: %r", self.run_id, future.exception())
