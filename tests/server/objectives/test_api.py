"""The HTTP side: templates, objectives on missions (and their errors), a run's verdicts, a
class's results table and CSV, and who may see them."""

from __future__ import annotations

import csv
import io
import time
from typing import Any

import httpx
from fastapi import FastAPI
from sqlalchemy import insert

from server.accounts.models import School
from server.objectives.models import RunPose
from server.runtime import runtime_of
from tests.server.conftest import Actor, MakeActor


async def _setup(client: httpx.AsyncClient, make_actor: MakeActor) -> dict[str, Any]:
    teacher = await make_actor("teacher")
    students = [await make_actor("student", username=f"stu{n}") for n in (1, 2)]
    yards = (await client.get("/api/yards", headers=teacher.headers)).json()["items"]
    mini = next(y["id"] for y in yards if y["name"] == "mini")
    rover = await client.post(
        "/api/rovers", json={"name": "obj-rover", "yard_id": mini}, headers=teacher.headers
    )
    assert rover.status_code == 201, rover.text
    made = await client.post("/api/classes", json={"name": "Mars 101"}, headers=teacher.headers)
    class_id = made.json()["id"]
    for student in students:
        added = await client.post(
            f"/api/classes/{class_id}/members",
            json={"user_id": student.id},
            headers=teacher.headers,
        )
        assert added.status_code in (200, 201), added.text
    return {
        "teacher": teacher,
        "students": students,
        "mini": mini,
        "rover": rover.json()["id"],
        "class_id": class_id,
    }


def _mission(ctx: dict[str, Any], **fields: Any) -> dict[str, Any]:
    return {
        "yard_id": ctx["mini"],
        "rover_id": ctx["rover"],
        "class_ids": [ctx["class_id"]],
        **fields,
    }


async def test_templates_are_listed_and_make_a_mission_in_one_step(
    client: httpx.AsyncClient, make_actor: MakeActor
) -> None:
    ctx = await _setup(client, make_actor)
    listed = await client.get("/api/mission-templates", headers=ctx["students"][0].headers)
    assert listed.status_code == 200
    templates = listed.json()["items"]
    assert len(templates) == 10 and all(t["teaches"] and t["objectives"] for t in templates)
    square = next(t for t in templates if t["slug"] == "square-by-script")
    made = await client.post(
        "/api/missions",
        json=_mission(ctx, template="square-by-script"),
        headers=ctx["teacher"].headers,
    )
    assert made.status_code == 201, made.text
    mission = made.json()
    assert mission["template"] == "square-by-script" and mission["kind"] == "script"
    assert mission["title"] == square["title"]
    assert [o["kind"] for o in mission["objectives"]] == ["waypoints", "max_scripts"]
    titled = await client.post(
        "/api/missions",
        json=_mission(ctx, template="first-look", title="Our first look"),
        headers=ctx["teacher"].headers,
    )
    assert titled.json()["title"] == "Our first look"
    unknown = await client.post(
        "/api/missions", json=_mission(ctx, template="moonwalk"), headers=ctx["teacher"].headers
    )
    assert unknown.status_code == 422 and unknown.json()["detail"][0]["loc"] == ["body", "template"]


async def test_bad_objectives_are_refused_with_the_field_named(
    client: httpx.AsyncClient, make_actor: MakeActor
) -> None:
    ctx = await _setup(client, make_actor)
    headers = ctx["teacher"].headers
    base = _mission(ctx, title="T", kind="script", uplink_delay_s=1, downlink_delay_s=1)
    cases = [
        ([{"kind": "photograph", "landmark": "purple-9"}], ["body", "objectives", 0, "landmark"]),
        ([{"kind": "reach", "x": 40, "y": 1}], ["body", "objectives", 0, "x"]),
        ([{"kind": "within", "seconds": "soon"}], ["body", "objectives", 0, "within", "seconds"]),
        ([{"kind": "max_scripts"}], ["body", "objectives", 0, "max_scripts", "count"]),
    ]
    for objectives, loc in cases:
        reply = await client.post(
            "/api/missions", json={**base, "objectives": objectives}, headers=headers
        )
        assert reply.status_code == 422, reply.text
        assert reply.json()["detail"][0]["loc"] == loc, reply.json()
    teamsim = {
        **base,
        "kind": "teamsim",
        "rover_id": None,
        "objectives": [{"kind": "photograph", "landmark": "red-1"}],
    }
    reply = await client.post("/api/missions", json=teamsim, headers=headers)
    assert reply.status_code == 422
    assert reply.json()["detail"][0]["loc"] == ["body", "objectives", 0, "kind"]
    made = await client.post("/api/missions", json=base, headers=headers)
    patched = await client.patch(
        f"/api/missions/{made.json()['id']}",
        json={"objectives": [{"kind": "reach", "landmark": "nowhere"}]},
        headers=headers,
    )
    assert patched.status_code == 422
    assert patched.json()["detail"][0]["loc"] == ["body", "objectives", 0, "landmark"]


async def _run(client: httpx.AsyncClient, mission_id: int, student: Actor) -> int:
    started = await client.post(f"/api/missions/{mission_id}/runs", headers=student.headers)
    assert started.status_code == 201, started.text
    run_id: int = started.json()["id"]
    return run_id


async def _poses(app: FastAPI, run_id: int, points: list[tuple[float, float]]) -> None:
    now = time.time()
    async with runtime_of(app).db.transaction() as session:
        await session.execute(
            insert(RunPose),
            [
                {
                    "run_id": run_id,
                    "t": now + 0.1 * n,
                    "source": "odom",
                    "x": x,
                    "y": y,
                    "theta": 0.0,
                    "sigma_xy": 0.0,
                    "sigma_theta": 0.0,
                }
                for n, (x, y) in enumerate(points)
            ],
        )


async def test_the_class_table_its_csv_and_who_sees_it(
    app: FastAPI, client: httpx.AsyncClient, make_actor: MakeActor
) -> None:
    ctx = await _setup(client, make_actor)
    teacher, (s1, s2) = ctx["teacher"], ctx["students"]
    mission = (
        await client.post(
            "/api/missions",
            json=_mission(ctx, template="drive-to-landmark"),
            headers=teacher.headers,
        )
    ).json()
    # s1: a failed attempt, then one that stops by red-1; s2: one failed attempt
    for student, points in [(s1, [(1.0, 1.0)]), (s1, [(5.0, 1.4)] * 30), (s2, [(2.0, 1.0)])]:
        run_id = await _run(client, mission["id"], student)
        await _poses(app, run_id, points)
        ended = await client.post(f"/api/runs/{run_id}/end", headers=student.headers)
        assert ended.status_code == 200, ended.text
    verdicts = await client.get(f"/api/runs/{run_id}/objectives", headers=s2.headers)
    assert verdicts.status_code == 200
    body = verdicts.json()
    assert [o["status"] for o in body["objectives"]] == ["failed", "met"]
    assert "never reached" in body["objectives"][0]["reason"]
    hidden = await client.get(f"/api/runs/{run_id}/objectives", headers=s1.headers)
    assert hidden.status_code == 404

    table = await client.get(f"/api/classes/{ctx['class_id']}/results", headers=teacher.headers)
    assert table.status_code == 200, table.text
    rows = {row["username"]: row for row in table.json()["items"]}
    assert rows["stu1"]["attempts"] == 2 and rows["stu1"]["best"] == 2 and rows["stu1"]["complete"]
    assert (
        rows["stu2"]["attempts"] == 1 and rows["stu2"]["best"] == 1 and not rows["stu2"]["complete"]
    )
    assert rows["stu1"]["time_s"] is not None and rows["stu1"]["scripts"] == 0

    sheet = await client.get(
        f"/api/classes/{ctx['class_id']}/results?format=csv", headers=teacher.headers
    )
    assert sheet.status_code == 200 and sheet.headers["content-type"].startswith("text/csv")
    lines = list(csv.DictReader(io.StringIO(sheet.text)))
    assert {(r["username"], r["best"], r["attempts"]) for r in lines} == {
        ("stu1", "2", "2"),
        ("stu2", "1", "1"),
    }

    own = await client.get(f"/api/classes/{ctx['class_id']}/results", headers=s2.headers)
    assert [row["username"] for row in own.json()["items"]] == ["stu2"]
    stranger = await make_actor("student")
    assert (
        await client.get(f"/api/classes/{ctx['class_id']}/results", headers=stranger.headers)
    ).status_code == 404
    other_teacher = await make_actor("teacher", school_id=await _second_school(app))
    assert (
        await client.get(f"/api/classes/{ctx['class_id']}/results", headers=other_teacher.headers)
    ).status_code == 404


async def _second_school(app: FastAPI) -> int:
    async with runtime_of(app).db.transaction() as session:
        session.add(School(id=2, name="Other School"))
    return 2


async def test_a_fixed_objective_regrades_the_stored_runs_and_attempts_stay_apart(
    app: FastAPI, client: httpx.AsyncClient, make_actor: MakeActor
) -> None:
    ctx = await _setup(client, make_actor)
    teacher, (student, _) = ctx["teacher"], ctx["students"]
    too_tight = [{"kind": "reach", "x": 3.0, "y": 1.0, "radius_m": 0.1}]
    mission = (
        await client.post(
            "/api/missions",
            json=_mission(
                ctx,
                title="Reach",
                kind="script",
                uplink_delay_s=0,
                downlink_delay_s=0,
                objectives=too_tight,
            ),
            headers=teacher.headers,
        )
    ).json()
    # two attempts: the first stops 0.25 m short of the point, the second far from it
    runs = []
    for points in ([(2.75, 1.0)] * 5, [(1.0, 1.0)] * 5):
        run_id = await _run(client, mission["id"], student)
        await _poses(app, run_id, points)
        ended = await client.post(f"/api/runs/{run_id}/end", headers=student.headers)
        assert ended.status_code == 200, ended.text
        runs.append(run_id)

    async def verdict(run_id: int) -> dict[str, Any]:
        reply = await client.get(f"/api/runs/{run_id}/objectives", headers=student.headers)
        assert reply.status_code == 200, reply.text
        body: dict[str, Any] = reply.json()["objectives"][0]
        return body

    assert (await verdict(runs[0]))["status"] == "failed"
    # the teacher finds the radius too tight and fixes it: the stored runs are graded again
    fixed = [{"kind": "reach", "x": 3.0, "y": 1.0, "radius_m": 0.3}]
    patched = await client.patch(
        f"/api/missions/{mission['id']}", json={"objectives": fixed}, headers=teacher.headers
    )
    assert patched.status_code == 200, patched.text
    first, second = await verdict(runs[0]), await verdict(runs[1])
    assert first["status"] == "met" and first["evidence"][0].startswith("pose:")
    assert second["status"] == "failed" and "closest 2.00 m" in second["reason"]
    table = await client.get(f"/api/classes/{ctx['class_id']}/results", headers=teacher.headers)
    row = next(r for r in table.json()["items"] if r["username"] == "stu1")
    assert row["attempts"] == 2 and row["best"] == 1 and row["best_run_id"] == runs[0]
