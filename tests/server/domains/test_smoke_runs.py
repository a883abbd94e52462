"""First checks: yards are seeded, a teacher registers a rover, a student starts a run."""

from __future__ import annotations

import httpx
import pytest

from tests.server.conftest import MakeActor

# runs on PostgreSQL and the Redis bus too: `pytest --backend=postgres-redis`
pytestmark = pytest.mark.backends


async def test_student_runs_a_mission(client: httpx.AsyncClient, make_actor: MakeActor) -> None:
    teacher = await make_actor("teacher")
    student = await make_actor("student")
    yards = (await client.get("/api/yards", headers=teacher.headers)).json()
    assert {y["name"] for y in yards["items"]} >= {"mini", "main"}
    mini = next(y for y in yards["items"] if y["name"] == "mini")
    rover = await client.post(
        "/api/rovers", json={"name": "r1", "yard_id": mini["id"]}, headers=teacher.headers
    )
    assert rover.status_code == 201, rover.text
    cls = await client.post("/api/classes", json={"name": "7b"}, headers=teacher.headers)
    assert cls.status_code == 201, cls.text
    added = await client.post(
        f"/api/classes/{cls.json()['id']}/members",
        json={"user_id": student.id},
        headers=teacher.headers,
    )
    assert added.status_code == 201, added.text
    mission = await client.post(
        "/api/missions",
        json={
            "title": "First drive",
            "yard_id": mini["id"],
            "rover_id": rover.json()["id"],
            "kind": "teleop",
            "uplink_delay_s": 5,
            "downlink_delay_s": 5,
            "class_ids": [cls.json()["id"]],
            "windows": {"up": {"period_s": 60, "open_s": 30}, "down": None},
        },
        headers=teacher.headers,
    )
    assert mission.status_code == 201, mission.text
    run = await client.post(f"/api/missions/{mission.json()['id']}/runs", headers=student.headers)
    assert run.status_code == 201, run.text
    assert run.json()["ws_path"] == f"/ws/runs/{run.json()['id']}"
    again = await client.post(f"/api/missions/{mission.json()['id']}/runs", headers=student.headers)
    assert again.status_code == 409
    taken = await client.post(
        f"/api/missions/{mission.json()['id']}/runs",
        json={"take_over": True},
        headers=teacher.headers,
    )
    assert taken.status_code == 201, taken.text
    old = await client.get(f"/api/runs/{run.json()['id']}", headers=student.headers)
    assert old.json()["status"] == "taken_over"
