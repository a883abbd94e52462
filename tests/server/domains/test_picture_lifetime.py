"""A run's pictures come down its mission's downlink like any message (held while the window
is closed, one delay late once it opens), and go when the run's rows go."""

from __future__ import annotations

import asyncio
import datetime as dt
import math
import time
from collections.abc import Iterator

import httpx
import pytest
from fastapi import FastAPI

from server.link.delayline import AlwaysOpen, Intervals, LineSpec, Periodic, plan
from server.objectives.models import RunPose
from server.runs.models import Run
from server.runs.pictures import PictureStore, picture_name
from server.runs.results import sent_by_now
from server.runtime import runtime_of
from tests.server.domains.conftest import World

JPEG = b"\xff\xd8\xff\xe0" + bytes(range(256)) * 8 + b"\xff\xd9"


@pytest.fixture
def store(app: FastAPI, world: World) -> Iterator[PictureStore]:
    store: PictureStore = runtime_of(app).picture_store
    yield store
    for run in ("X", "Y"):  # the app's data folder outlives this test's database
        store.remove_run(world.ids[run])


@pytest.mark.parametrize(
    "window",
    [
        AlwaysOpen(),
        Periodic(period_s=100.0, open_s=30.0, offset_s=20.0),
        Intervals(((10.0, 40.0), (70.0, 75.0), (200.0, 300.0))),
    ],
)
def test_the_cutoff_is_what_the_delay_line_has_delivered_by_then(window: object) -> None:
    """A message sent at t has arrived by `now` exactly when it was sent by the cutoff, for
    every t, as the delay line plans it."""
    spec = LineSpec(delay_s=4.0, window=window)  # type: ignore[arg-type]
    start = 1_000.0
    for now_rel in range(0, 400, 7):
        now = start + now_rel
        cutoff = sent_by_now(window, start, 4.0, now)  # type: ignore[arg-type]
        for sent_rel in range(0, now_rel + 1):
            sent = start + sent_rel
            if sent == cutoff:
                continue  # the instant a span closes: half-open, either side is right
            slot = plan(spec, start, sent, 0)
            arrived = slot.due is not None and slot.due <= now
            assert arrived == (sent < cutoff), (now_rel, sent_rel, cutoff - start)


def test_nothing_has_come_down_before_the_window_first_opens() -> None:
    assert sent_by_now(Periodic(100.0, 10.0, 50.0), 0.0, 5.0, 40.0) == -math.inf
    assert sent_by_now(Intervals(((60.0, 70.0),)), 0.0, 5.0, 40.0) == -math.inf


async def test_a_picture_is_held_while_the_downlink_window_is_closed(
    app: FastAPI, client: httpx.AsyncClient, world: World, store: PictureStore
) -> None:
    run_id, teacher, student = world.ids["X"], world.headers("teacher"), world.headers("student")
    now = time.time()
    elapsed = 600.0  # the run began ten minutes ago
    async with runtime_of(app).db.transaction() as session:
        run = await session.get(Run, run_id)
        assert run is not None
        run.started_at = dt.datetime.fromtimestamp(now - elapsed, dt.UTC)

    async def set_down_window(intervals: list[list[float]]) -> None:
        windows = {"up": None, "down": {"intervals": intervals}}
        answer = await client.patch(
            f"/api/missions/{world.ids['M']}", json={"windows": windows}, headers=teacher
        )
        assert answer.status_code == 200, answer.text

    # the downlink was open until a minute ago, and opens again in an hour
    await set_down_window([[0, elapsed - 60], [elapsed + 3600, elapsed + 7200]])
    before = now - 120  # taken while the window was open: down 2.5 s later
    during = now - 30  # taken while it is closed: held
    for key, when in (("r1u1:0", before), ("r1u1:1", during)):
        await asyncio.to_thread(store.save, run_id, key, "front", when, when, JPEG)
    async with runtime_of(app).db.transaction() as session:
        for t in (before, during):
            session.add(RunPose(run_id=run_id, t=t, source="odom", x=t - now, y=1.0, theta=0.0))

    async def shown(headers: dict[str, str]) -> list[str]:
        answer = await client.get(f"/api/runs/{run_id}/pictures", headers=headers)
        assert answer.status_code == 200, answer.text
        return [p["key"] for p in answer.json()["items"]]

    held = f"/api/runs/{run_id}/pictures/{picture_name('r1u1:1')}"
    assert await shown(student) == ["r1u1:0"]
    assert (await client.get(held, headers=student)).status_code == 404
    record = (await client.get(f"/api/runs/{run_id}/record", headers=student)).json()
    assert [p[1] for p in record["track"]["odom"]] == [pytest.approx(before - now)]
    # a teacher sees the rover as it is
    assert await shown(teacher) == ["r1u1:0", "r1u1:1"]
    assert (await client.get(held, headers=teacher)).status_code == 200

    # the window opened 10 s ago: what it held has come down; what is taken now has not yet
    await set_down_window([[0, elapsed - 60], [elapsed - 10, elapsed + 3600]])
    fresh = time.time()
    await asyncio.to_thread(store.save, run_id, "r1u1:2", "front", fresh, fresh, JPEG)
    assert await shown(student) == ["r1u1:0", "r1u1:1"]
    assert (await client.get(held, headers=student)).status_code == 200
    # another school's student sees none of it
    other = await client.get(f"/api/runs/{run_id}/pictures", headers=world.headers("student3"))
    assert other.status_code == 404


async def test_a_runs_pictures_are_deleted_with_its_rows(
    app: FastAPI, client: httpx.AsyncClient, world: World, store: PictureStore
) -> None:
    kept, deleted = world.ids["Y"], world.ids["X"]
    for run_id in (kept, deleted):
        await asyncio.to_thread(store.save, run_id, "r1u1:0", "front", None, time.time(), JPEG)
    recorder = runtime_of(app).picture_recorder
    assert await recorder.sweep() == []  # both runs exist: nothing goes
    # deleting the mission deletes its runs (the database's cascade), and so their pictures
    ended = await client.post(f"/api/runs/{deleted}/end", headers=world.headers("student"))
    assert ended.status_code == 200, ended.text
    answer = await client.delete(
        f"/api/missions/{world.ids['M']}", headers=world.headers("teacher")
    )
    assert answer.status_code == 204, answer.text
    assert await recorder.sweep() == [deleted]
    assert not store.run_dir(deleted).exists()
    assert [p.key for p in store.pictures(kept)] == ["r1u1:0"]
    assert store.run_ids() == [kept]
