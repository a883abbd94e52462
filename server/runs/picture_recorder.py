"""Keeps the pictures a run's scripts take: listens to the rover's camera topics, stores captures.

For every active run the hub carries, it listens on the undelayed channels
`live:{run_id}:/camera/{name}/image/compressed` of the topics the run's rover advertised
(checked every `sync_s`). A frame whose `header.frame_id` is `capture:{key}` is a capture:
it is decoded and queued (at most `max_queued`; past that it is dropped and logged), and one
watched task writes the queue to the `PictureStore` in a thread. Ordinary frames cost one
substring test. What a student may see of them is decided where they are read
(`results.run_pictures`), not here.

The pictures go with their run: every `sweep_s` the folders of runs whose rows are gone
(deleted with their mission or their driver, or by a retention job, in any process, by the
database's cascades as much as by the ORM) are removed, so no path that deletes runs has to
remember the files.
"""

from __future__ import annotations

import asyncio
import base64
import binascii
import contextlib
import logging
import re
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import orjson
from sqlalchemy import select

from server.core.database import Database
from server.link.hub import Hub
from server.runs.models import Run
from server.runs.pictures import CAPTURE_PREFIX, PictureRefused, PictureStore
from server.runs.record import stamp_seconds

log = logging.getLogger(__name__)

DEFAULT_CAMERA_TOPIC = "/camera/front/image/compressed"
SWEEP_BATCH = 500  # run ids a sweep looks up in one query
CAMERA_TOPIC = re.compile(r"^/camera/([A-Za-z0-9_\-]{1,64})/image/compressed$")


@dataclass(frozen=True)
class PictureRecorderConfig:
    sync_s: float = 0.25
    max_queued: int = 16
    sweep_s: float = 5.0  # how soon the pictures of a deleted run are deleted


@dataclass
class _Listening:
    user_id: int
    topics: dict[str, Callable[[], None]] = field(default_factory=dict)


@dataclass(frozen=True)
class _Capture:
    run_id: int
    user_id: int
    key: str
    camera: str
    stamp: float | None
    received: float
    jpeg: bytes


def capture_of(frame: str) -> tuple[str, float | None, bytes] | None:
    """(key, stamp, jpeg) of a camera frame that is a capture; None for any other frame."""
    if CAPTURE_PREFIX not in frame:  # the cheap test every frame takes
        return None
    try:
        msg = orjson.loads(frame).get("msg") or {}
        header = msg.get("header") or {}
        frame_id = str(header.get("frame_id", ""))
        if not frame_id.startswith(CAPTURE_PREFIX):
            return None
        jpeg = base64.b64decode(msg.get("data", ""), validate=True)
    except (orjson.JSONDecodeError, AttributeError, TypeError, binascii.Error):
        return None
    return frame_id[len(CAPTURE_PREFIX) :], stamp_seconds(header.get("stamp")), jpeg


class PictureRecorder:
    def __init__(
        self,
        db: Database,
        hub: Hub,
        store: PictureStore,
        config: PictureRecorderConfig | None = None,
    ) -> None:
        self.db = db
        self.hub = hub
        self.store = store
        self.config = config or PictureRecorderConfig()
        self.listening: dict[int, _Listening] = {}
        self.queue: asyncio.Queue[_Capture] = asyncio.Queue(self.config.max_queued)
        self.user_bytes: dict[int, int] = {}  # what each driver's runs keep, once counted
        self.dropped = 0
        self._tasks: list[asyncio.Task[None]] = []

    async def start(self) -> None:
        self._tasks = [
            asyncio.create_task(self._sync_forever(), name="picture-sync"),
            asyncio.create_task(self._write_forever(), name="picture-writer"),
            asyncio.create_task(self._sweep_forever(), name="picture-sweeper"),
        ]

    async def stop(self) -> None:
        for task in self._tasks:
            task.cancel()
        for task in self._tasks:
            with contextlib.suppress(asyncio.CancelledError):
                await task
        for listening in self.listening.values():
            for unsubscribe in listening.topics.values():
                unsubscribe()
        self.listening.clear()

    async def _sync_forever(self) -> None:
        while True:
            await asyncio.sleep(self.config.sync_s)
            try:
                self.sync()
            except Exception:
                log.exception("the picture recorder could not follow the runs; retrying")

    async def _sweep_forever(self) -> None:
        while True:
            await asyncio.sleep(self.config.sweep_s)
            try:
                await self.sweep()
            except Exception:
                log.exception("the pictures of deleted runs could not be removed; retrying")

    async def sweep(self) -> list[int]:
        """Remove the pictures of the runs that no longer exist; returns their ids."""
        kept = await asyncio.to_thread(self.store.run_ids)
        gone: list[int] = []
        for start in range(0, len(kept), SWEEP_BATCH):
            batch = kept[start : start + SWEEP_BATCH]
            async with self.db.transaction() as session:
                found = set(await session.scalars(select(Run.id).where(Run.id.in_(batch))))
            gone += [run_id for run_id in batch if run_id not in found]
        for run_id in gone:
            await asyncio.to_thread(self.store.remove_run, run_id)
        if gone:
            log.info("removed the pictures of %d deleted runs", len(gone))
            self.user_bytes.clear()  # counted again from what is left
        return gone

    def sync(self) -> None:
        """Listen to the camera topics of the active runs' rovers; stop for the others."""
        # (the hub's active runs, not every run it ever held: this runs four times a second)
        active = {
            run_id: state.link
            for run_id, state in self.hub.active.items()
            if state.link.rover_id is not None
        }
        for run_id in set(self.listening) - set(active):
            for unsubscribe in self.listening.pop(run_id).topics.values():
                unsubscribe()
        for run_id, link in active.items():
            listening = self.listening.setdefault(run_id, _Listening(link.user_id))
            rover = self.hub.rovers.get(link.rover_id) if link.rover_id is not None else None
            advertised = getattr(rover, "advertised", {}) if rover is not None else {}
            # the front camera's even when the rover did not advertise it first
            for topic in {DEFAULT_CAMERA_TOPIC, *advertised}:
                match = CAMERA_TOPIC.match(topic)
                if match and topic not in listening.topics:
                    handler = self._handler(run_id, link.user_id, match.group(1))
                    channel = f"live:{run_id}:{topic}"
                    listening.topics[topic] = self.hub.bus.subscribe(channel, handler)

    def _handler(self, run_id: int, user_id: int, camera: str) -> Callable[[str, bool], None]:
        def receive(frame: str, _thin: bool) -> None:
            capture = capture_of(frame)
            if capture is None:
                return
            key, stamp, jpeg = capture
            item = _Capture(run_id, user_id, key, camera, stamp, time.time(), jpeg)
            try:
                self.queue.put_nowait(item)
            except asyncio.QueueFull:
                self.dropped += 1
                log.warning(
                    "run %s: picture %s dropped, %d waiting", run_id, key, self.queue.qsize()
                )

        return receive

    async def _write_forever(self) -> None:
        while True:
            item = await self.queue.get()
            try:
                await self.write(item)
            except PictureRefused as refused:
                log.warning("run %s: picture %s not kept: %s", item.run_id, item.key, refused)
            except Exception:
                log.exception("run %s: picture %s could not be written", item.run_id, item.key)

    async def write(self, item: _Capture) -> None:
        used = self.user_bytes.get(item.user_id)
        if used is None:
            async with self.db.transaction() as session:
                run_ids = list(
                    await session.scalars(select(Run.id).where(Run.user_id == item.user_id))
                )
            used = await asyncio.to_thread(self.store.bytes_of_runs, run_ids)
        await asyncio.to_thread(self.store.check, item.run_id, len(item.jpeg), used)
        await asyncio.to_thread(
            self.store.save,
            item.run_id,
            item.key,
            item.camera,
            item.stamp,
            item.received,
            item.jpeg,
        )
        self.user_bytes[item.user_id] = used + len(item.jpeg)
