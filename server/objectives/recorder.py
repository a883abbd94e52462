"""The pose recorder: keeps a thinned copy of each active run's pose telemetry for the checker.

It listens on the bus's undelayed channels `live:{run_id}:{topic}` (what the rover published,
as it reached the server) of every active run this process's hub carries, keeps at most one
sample per `min_interval_s` per source and at most `max_per_run` per run (then it stops
recording that run and logs why), and writes what it kept every `flush_s` in one transaction.
Its one task is watched: a failure is logged with its traceback and the loop goes on; rows
that could not be written are dropped after `max_buffered` wait (never an unbounded queue).
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import orjson
from sqlalchemy import bindparam, func, insert, select

from server.core.database import Database
from server.core.unit_of_work import read_rows
from server.link.hub import Hub
from server.objectives.models import RunPose
from server.objectives.poses import POSE_TOPICS, pose_of
from server.runs.models import RunStatus

log = logging.getLogger(__name__)

# built once, bound at each call: the samples stored of each of some runs
_STORED_BY_RUN = (
    select(RunPose.run_id, func.count(RunPose.id))
    .where(RunPose.run_id.in_(bindparam("run_ids", expanding=True)))
    .group_by(RunPose.run_id)
)


@dataclass(frozen=True)
class RecorderConfig:
    min_interval_s: float = 0.2  # per run and source: 5 samples a second
    max_per_run: int = 36_000  # two hours at 5 Hz
    flush_s: float = 0.5
    max_buffered: int = 100_000  # rows waiting for the database, all runs together


@dataclass
class _Track:
    count: int
    last_t: dict[str, float] = field(default_factory=dict)
    unsubscribe: list[Callable[[], None]] = field(default_factory=list)
    full: bool = False


class PoseRecorder:
    def __init__(self, db: Database, hub: Hub, config: RecorderConfig | None = None) -> None:
        self.db = db
        self.hub = hub
        self.config = config or RecorderConfig()
        self.tracks: dict[int, _Track] = {}
        self.buffer: list[dict[str, Any]] = []
        self.dropped = 0
        self._task: asyncio.Task[None] | None = None

    async def start(self) -> None:
        self._task = asyncio.create_task(self._run_forever(), name="pose-recorder")

    async def stop(self) -> None:
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._task
        for track in self.tracks.values():
            for unsubscribe in track.unsubscribe:
                unsubscribe()
        self.tracks.clear()
        with contextlib.suppress(Exception):
            await self.flush()

    async def _run_forever(self) -> None:
        while True:
            await asyncio.sleep(self.config.flush_s)
            try:
                await self.sync()
                await self.flush()
            except Exception:  # the database is busy or gone: the rows wait, bounded
                log.exception("the pose recorder could not write; retrying")

    async def sync(self) -> None:
        """Listen to the active runs the hub carries; stop listening to the others."""
        # (the hub's index of its active runs: not a walk through every run it holds)
        active = {
            run_id
            for run_id, state in list(self.hub.active.items())
            if state.link.status is RunStatus.active and state.link.rover_id is not None
        }
        for run_id in set(self.tracks) - active:
            for unsubscribe in self.tracks.pop(run_id).unsubscribe:
                unsubscribe()
        new = active - set(self.tracks)
        if not new:
            return
        # what each new run has stored already, in one statement (a class starts at once)
        async with self.db.transaction() as session:
            stored = dict(await read_rows(session, _STORED_BY_RUN, {"run_ids": sorted(new)}))
        for run_id in new:
            track = self.tracks[run_id] = _Track(count=int(stored.get(run_id, 0)))
            for topic in POSE_TOPICS:
                track.unsubscribe.append(
                    self.hub.bus.subscribe(f"live:{run_id}:{topic}", self._handler(run_id, topic))
                )

    def _handler(self, run_id: int, topic: str) -> Callable[[str, bool], None]:
        source = POSE_TOPICS[topic].value

        def receive(frame: str, _thin: bool) -> None:
            track = self.tracks.get(run_id)
            if track is None or track.full:
                return
            now = time.time()
            if now - track.last_t.get(source, 0.0) < self.config.min_interval_s:
                return
            try:
                msg = orjson.loads(frame).get("msg")
            except (orjson.JSONDecodeError, AttributeError):
                return
            pose = pose_of(topic, msg)
            if pose is None:
                return
            if track.count >= self.config.max_per_run:
                track.full = True
                log.warning("run %s: %d pose samples kept, no more", run_id, track.count)
                return
            if len(self.buffer) >= self.config.max_buffered:
                self.dropped += 1
                return
            track.last_t[source] = now
            track.count += 1
            x, y, theta, sigma_xy, sigma_theta = pose
            self.buffer.append(
                {
                    "run_id": run_id,
                    "t": now,
                    "source": source,
                    "x": x,
                    "y": y,
                    "theta": theta,
                    "sigma_xy": sigma_xy,
                    "sigma_theta": sigma_theta,
                }
            )

        return receive

    async def flush(self) -> None:
        if not self.buffer:
            return
        rows, self.buffer = self.buffer, []
        try:
            async with self.db.transaction() as session:
                await session.execute(insert(RunPose), rows)
        except Exception:
            self.buffer[:0] = rows[: self.config.max_buffered]  # try again next time
            raise
