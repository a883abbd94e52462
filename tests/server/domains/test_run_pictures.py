"""What a run keeps beside its messages: the pictures its script took, and the track of its
pose telemetry; and what of it a viewer sees before it has arrived (nothing)."""

from __future__ import annotations

import asyncio
import base64
import datetime as dt
import io
import json
import math
import time
from pathlib import Path
from typing import Any

import httpx
import orjson
import pytest
from fastapi import FastAPI
from mcap.reader import make_reader

from server.link.models import LinkMessage, MessageStatus
from server.link.topics import Direction, Priority
from server.objectives.models import RunPose
from server.runs.picture_recorder import capture_of
from server.runs.pictures import PictureLimits, PictureRefused, PictureStore, picture_name
from server.runtime import runtime_of
from tests.server.domains.conftest import World

JPEG = b"\xff\xd8\xff\xe0" + bytes(range(256)) * 8 + b"\xff\xd9"


def _event_row(
    run_id: int, seq: int, event: dict, sent: dt.datetime, due: dt.datetime
) -> LinkMessage:
    payload = orjson.dumps({"op": "publish", "topic": "/marsyard/events", "msg": event}).decode()
    arrived = due <= dt.datetime.now(dt.UTC)
    return LinkMessage(
        run_id=run_id,
        direction=Direction.down,
        seq=seq,
        op="publish",
        topic="/marsyard/events",
        priority=Priority.event,
        payload=payload,
        size_bytes=len(payload),
        status=MessageStatus.delivered if arrived else MessageStatus.queued,
        bypass=False,
        sent_at=sent,
        departed_at=sent,
        due_at=due,
        delivered_at=due if arrived else None,
        note="",
    )


def _capture(step: int, x: float) -> dict:
    return {
        "kind": "capture",
        "command_id": "r1u1",
        "step": step,
        "line": step + 1,
        "camera": "front",
        "pose": {"x": x, "y": 1.0, "theta": 0.0},
    }


@pytest.fixture
def store(app: FastAPI, world: World) -> PictureStore:
    store: PictureStore = runtime_of(app).picture_store
    yield store
    store.remove_run(world.ids["X"])  # the app's data folder outlives this test's database


async def test_a_picture_is_shown_with_its_capture_once_it_has_arrived(
    app: FastAPI, client: httpx.AsyncClient, world: World, store: PictureStore
) -> None:
    run_id = world.ids["X"]
    now = dt.datetime.now(dt.UTC)
    long_ago = time.time() - 600
    await asyncio.to_thread(store.save, run_id, "r1u1:0", "front", long_ago, long_ago, JPEG)
    # the second was taken now: on a 2.5 s downlink, neither it nor its event has arrived
    await asyncio.to_thread(store.save, run_id, "r1u1:1", "front", time.time(), time.time(), JPEG)
    async with runtime_of(app).db.transaction() as session:
        session.add_all(
            [
                _event_row(
                    run_id,
                    1,
                    _capture(0, 1.5),
                    now - dt.timedelta(minutes=10),
                    now - dt.timedelta(minutes=9),
                ),
                _event_row(run_id, 2, _capture(1, 2.5), now, now + dt.timedelta(seconds=2.5)),
            ]
        )
    student = world.headers("student")
    record = (await client.get(f"/api/runs/{run_id}/record", headers=student)).json()
    assert [c["step"] for c in record["captures"]] == [0]
    assert [m["msg"] for m in record["messages"]][1] is None  # on its way: not readable yet
    picture = record["captures"][0]["picture"]
    assert picture["name"] == picture_name("r1u1:0") and picture["camera"] == "front"
    assert [p["name"] for p in record["pictures"]] == [picture["name"]]

    image = await client.get(picture["url"], headers=student)
    assert image.status_code == 200 and image.headers["content-type"] == "image/jpeg"
    assert image.content == JPEG
    early = await client.get(
        f"/api/runs/{run_id}/pictures/{picture_name('r1u1:1')}", headers=student
    )
    assert early.status_code == 404
    # another school's student does not see the run, nor its pictures
    other = await client.get(picture["url"], headers=world.headers("student3"))
    assert other.status_code == 404
    bad = await client.get(f"/api/runs/{run_id}/pictures/..%2Fsecret", headers=student)
    assert bad.status_code in (404, 422)

    mcap = await client.get(f"/api/runs/{run_id}/export?format=mcap", headers=student)
    reader = make_reader(io.BytesIO(mcap.content))
    pictures = [
        (channel.topic, schema.name, json.loads(message.data))
        for schema, channel, message in reader.iter_messages()
        if channel.topic == "/marsyard/pictures"
    ]
    assert len(pictures) == 1
    _topic, schema_name, message = pictures[0]
    assert schema_name == "foxglove.CompressedImage"
    assert base64.b64decode(message["data"]) == JPEG and message["format"] == "jpeg"


async def test_the_record_has_the_recorded_odometry_track_up_to_what_has_arrived(
    app: FastAPI, client: httpx.AsyncClient, world: World
) -> None:
    run_id = world.ids["X"]
    now = time.time()
    async with runtime_of(app).db.transaction() as session:
        session.add_all(
            [
                RunPose(
                    run_id=run_id,
                    t=now - 60 + i,
                    source=source,
                    x=1.0 + i / 10,
                    y=1.0,
                    theta=0.1,
                    sigma_xy=0.05,
                    sigma_theta=0.01,
                )
                for i in range(30)
                for source in ("odom", "estimate", "truth")
            ]
            # sent a moment ago: still on its way down to the student
            + [RunPose(run_id=run_id, t=now, source="odom", x=9.0, y=9.0, theta=0.0)]
        )
    record = (
        await client.get(f"/api/runs/{run_id}/record", headers=world.headers("student"))
    ).json()
    track = record["track"]
    assert set(track) == {"odom", "estimate"}  # the truth is the teacher's
    assert len(track["odom"]) == 30 and track["odom"][-1][1] == pytest.approx(3.9)
    assert track["estimate"][0][4] == pytest.approx(0.05)
    assert record["final_pose"]["x"] == pytest.approx(3.9)
    teacher = (
        await client.get(f"/api/runs/{run_id}/record", headers=world.headers("teacher"))
    ).json()
    assert set(teacher["track"]) == {"odom", "estimate", "truth"}
    assert teacher["track"]["odom"][-1][1] == pytest.approx(9.0)

    # the download carries the same track, as poses Foxglove draws, logged at their times
    mcap = await client.get(
        f"/api/runs/{run_id}/export?format=mcap", headers=world.headers("student")
    )
    poses: dict[str, list[tuple[int, dict[str, Any]]]] = {}
    for schema, channel, message in make_reader(io.BytesIO(mcap.content)).iter_messages():
        if channel.topic.startswith("/marsyard/track/"):
            assert schema.name == "foxglove.PoseInFrame"
            poses.setdefault(channel.topic, []).append((message.log_time, json.loads(message.data)))
    assert set(poses) == {"/marsyard/track/odom", "/marsyard/track/estimate"}
    odom = poses["/marsyard/track/odom"]
    assert [at for at, _pose in odom] == [int(sample[0] * 1e9) for sample in track["odom"]]
    assert len(odom) == 30 and odom[-1][1]["pose"]["position"]["x"] == pytest.approx(3.9)
    turn = odom[0][1]["pose"]["orientation"]
    assert 2 * math.atan2(turn["z"], turn["w"]) == pytest.approx(0.1)


def test_the_store_keeps_its_bounds(tmp_path: Path) -> None:
    store = PictureStore(
        tmp_path,
        PictureLimits(max_bytes=10_000, per_run=2, per_run_bytes=20_000, per_user_bytes=30_000),
    )
    store.check(1, len(JPEG), 0)
    with pytest.raises(PictureRefused, match="over 10000"):
        store.check(1, 10_001, 0)
    with pytest.raises(PictureRefused, match="driver"):
        store.check(1, 1_000, 29_500)
    store.save(1, "a:0", "front", None, 1.0, JPEG)
    store.save(1, "a:0", "front", None, 2.0, JPEG)  # the same capture again replaces it
    store.save(1, "a:1", "front", None, 3.0, JPEG)
    assert [p.key for p in store.pictures(1)] == ["a:0", "a:1"]
    with pytest.raises(PictureRefused, match="the most kept"):
        store.check(1, len(JPEG), 0)
    with pytest.raises(PictureRefused, match="not a JPEG"):
        store.save(2, "b:0", "front", None, 1.0, b"GIF89a")
    assert store.read(1, "../1/x") is None and store.bytes_of_runs([1, 2]) == 2 * len(JPEG)


def test_only_a_capture_frame_is_taken_for_a_picture() -> None:
    data = base64.b64encode(JPEG).decode()
    frame = {"op": "publish", "topic": "/camera/front/image/compressed"}
    ordinary = {**frame, "msg": {"header": {"frame_id": "front"}, "format": "jpeg", "data": data}}
    assert capture_of(json.dumps(ordinary)) is None
    header = {"frame_id": "capture:r1u1:2", "stamp": {"sec": 5, "nanosec": 0}}
    capture = {**frame, "msg": {"header": header, "format": "jpeg", "data": data}}
    assert capture_of(json.dumps(capture)) == ("r1u1:2", 5.0, JPEG)
    broken = {**frame, "msg": {"header": {"frame_id": "capture:x:1"}, "data": "not base64!"}}
    assert capture_of(json.dumps(broken)) is None
    # the recorder end to end, from a rover's socket to the results page and the MCAP:
    # tests/web/test_console_record.py
