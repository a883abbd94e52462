"""A run's record (the page's source), its downloads (JSON, CSV, MCAP) and a script's preview."""

from __future__ import annotations

import csv
import datetime as dt
import io
import json

import httpx
import orjson
from fastapi import FastAPI
from mcap.reader import make_reader

from server.link.models import LinkMessage, MessageStatus
from server.link.topics import Direction, Priority
from server.runtime import runtime_of
from tests.server.domains.conftest import World

# an hour ago: every message of the record has arrived (a record hides what has not yet)
T0 = (dt.datetime.now(dt.UTC) - dt.timedelta(hours=1)).replace(second=0, microsecond=0)


def _row(
    run_id: int, direction: Direction, seq: int, topic: str, msg: dict, at_s: float
) -> LinkMessage:
    sent = T0 + dt.timedelta(seconds=at_s)
    payload = orjson.dumps({"op": "publish", "topic": topic, "msg": msg}).decode()
    return LinkMessage(
        run_id=run_id,
        direction=direction,
        seq=seq,
        op="publish",
        topic=topic,
        priority=Priority.event if direction is Direction.down else Priority.command,
        payload=payload,
        size_bytes=len(payload),
        status=MessageStatus.delivered,
        bypass=False,
        sent_at=sent,
        departed_at=sent,
        due_at=sent + dt.timedelta(seconds=2),
        delivered_at=sent + dt.timedelta(seconds=2),
        note="",
    )


def _event(kind: str, x: float, y: float, **more: object) -> dict:
    return {"kind": kind, "step": 0, "line": 1, "pose": {"x": x, "y": y, "theta": 0.5}, **more}


async def _store(app: FastAPI, run_id: int) -> None:
    async with runtime_of(app).db.transaction() as session:
        session.add_all(
            [
                _row(run_id, Direction.up, 1, "/marsyard/script", {"id": "r1u1", "steps": []}, 0),
                _row(
                    run_id,
                    Direction.down,
                    1,
                    "/marsyard/events",
                    _event("step_started", 1.0, 1.0),
                    1,
                ),
                _row(run_id, Direction.down, 2, "/marsyard/events", {"kind": "script_started"}, 2),
                _row(
                    run_id,
                    Direction.down,
                    3,
                    "/marsyard/events",
                    _event("capture", 1.5, 1.2, camera="front"),
                    3,
                ),
                _row(
                    run_id, Direction.down, 4, "/marsyard/events", _event("step_done", 2.0, 1.4), 4
                ),
            ]
        )


async def test_the_record_has_every_message_the_events_and_the_path(
    app: FastAPI, client: httpx.AsyncClient, world: World
) -> None:
    run_id = world.ids["X"]
    await _store(app, run_id)
    reply = await client.get(f"/api/runs/{run_id}/record", headers=world.headers("student"))
    assert reply.status_code == 200, reply.text
    record = reply.json()
    assert record["run"]["id"] == run_id
    assert [m["topic"] for m in record["messages"]][:2] == ["/marsyard/script", "/marsyard/events"]
    delivered = dt.datetime.fromisoformat(record["messages"][1]["delivered_at"])
    assert delivered == T0 + dt.timedelta(seconds=3)
    assert [e["kind"] for e in record["events"]] == [
        "step_started",
        "script_started",
        "capture",
        "step_done",
    ]
    # an event without a pose adds no point to the path
    assert [(p["x"], p["y"]) for p in record["path"]] == [(1.0, 1.0), (1.5, 1.2), (2.0, 1.4)]
    assert record["final_pose"] == {**record["path"][-1]}
    assert [c["camera"] for c in record["captures"]] == ["front"]


async def test_the_downloads_carry_the_same_messages(
    app: FastAPI, client: httpx.AsyncClient, world: World
) -> None:
    run_id = world.ids["X"]
    await _store(app, run_id)
    headers = world.headers("teacher")
    as_json = await client.get(f"/api/runs/{run_id}/export?format=json", headers=headers)
    assert as_json.headers["content-disposition"] == f'attachment; filename="run-{run_id}.json"'
    assert len(json.loads(as_json.content)["messages"]) == 5

    as_csv = await client.get(f"/api/runs/{run_id}/export?format=csv", headers=headers)
    rows = list(csv.DictReader(io.StringIO(as_csv.text)))
    assert [r["topic"] for r in rows].count("/marsyard/events") == 4
    assert json.loads(rows[1]["msg"])["kind"] == "step_started"

    as_mcap = await client.get(f"/api/runs/{run_id}/export?format=mcap", headers=headers)
    reader = make_reader(io.BytesIO(as_mcap.content))
    summary = reader.get_summary()
    assert summary is not None
    topics = {channel.topic: channel for channel in summary.channels.values()}
    assert set(topics) == {"/marsyard/script", "/marsyard/events"}
    assert summary.schemas[topics["/marsyard/events"].schema_id].name == "marsyard_msgs/Event"
    assert all(c.message_encoding == "json" for c in topics.values())
    messages = list(reader.iter_messages())
    assert len(messages) == 5
    # logged at delivery, published when sent
    _schema, _channel, first = messages[0]
    assert first.log_time - first.publish_time == 2_000_000_000
    assert json.loads(messages[-1][2].data)["kind"] == "step_done"

    bad = await client.get(f"/api/runs/{run_id}/export?format=xlsx", headers=headers)
    assert bad.status_code == 422 and "format" in bad.text


async def test_a_preview_flags_the_first_step_that_leaves_the_yard(
    client: httpx.AsyncClient, world: World
) -> None:
    run_id = world.ids["X"]
    headers = world.headers("student")
    start = {"x": 1.0, "y": 1.0, "heading_deg": 0.0}
    script = "forward 0.5\nturn 90\nforward 15\n"
    reply = await client.post(
        f"/api/runs/{run_id}/script/preview", json={"text": script, "start": start}, headers=headers
    )
    assert reply.status_code == 200, reply.text
    answer = reply.json()
    assert answer["points"][0] | {"t": 0} == {**answer["points"][0], "x": 1.0, "y": 1.0}
    problem = answer["first_problem"]
    assert problem is not None and problem["line"] == 3 and problem["outside"]
    assert answer["duration_s"] > 75  # 15 m at 0.2 m/s

    fine = await client.post(
        f"/api/runs/{run_id}/script/preview",
        json={"text": "forward 0.5\n", "start": start},
        headers=headers,
    )
    assert fine.json()["first_problem"] is None
    assert abs(fine.json()["points"][-1]["x"] - 1.5) < 1e-9

    typo = await client.post(
        f"/api/runs/{run_id}/script/preview", json={"text": "forwrd 1\n"}, headers=headers
    )
    assert typo.status_code == 422
    assert typo.json()["detail"][0]["line"] == 1


async def test_a_run_names_its_driver_and_rover_for_whoever_sees_it(
    client: httpx.AsyncClient, world: World
) -> None:
    run_id = world.ids["X"]
    for role in ("student", "teacher", "admin"):
        run = (await client.get(f"/api/runs/{run_id}", headers=world.headers(role))).json()
        assert (run["driver_name"], run["rover_name"]) == ("w-student", "R"), role
    listed = (await client.get("/api/runs", headers=world.headers("teacher"))).json()["items"]
    assert {r["id"]: r["rover_name"] for r in listed}[world.ids["Y"]] == "R2"
