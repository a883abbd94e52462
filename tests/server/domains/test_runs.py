"""Runs: one driving run per rover, take-over, ending, and what get_run_for tells the link."""

from __future__ import annotations

import asyncio
from types import SimpleNamespace

import httpx
import pytest
from fastapi import FastAPI

from server.core.database import utcnow
from server.core.errors import NotFound
from server.core.unit_of_work import KeptGreenletSession
from server.runs.models import Run, RunStatus
from server.runs.service import RunAccess, _ended, end_run, get_run_for
from server.runtime import runtime_of
from tests.server.domains.conftest import World, fingerprint, mission_body


async def _access(app: FastAPI, world: World, role: str, run: str | int) -> RunAccess:
    run_id = world.ids[run] if isinstance(run, str) else run
    async with runtime_of(app).db.transaction() as session:
        found, access = await get_run_for(session, world.user(role), run_id)
        assert found.id == run_id and found.mission.id == found.mission_id
        return access


async def test_a_run_answers_with_its_socket(client: httpx.AsyncClient, world: World) -> None:
    reply = await client.post(
        f"/api/missions/{world.ids['M_idle']}/runs", headers=world.headers("student")
    )
    assert reply.status_code == 201, reply.text
    run = reply.json()
    assert run["status"] == "active" and run["ended_at"] is None
    assert run["ws_path"] == f"/ws/runs/{run['id']}"
    assert run["mission_id"] == world.ids["M_idle"] and run["rover_id"] == world.ids["R_idle"]
    assert run["user_id"] == world.ids["student"]
    again = await client.get(f"/api/runs/{run['id']}", headers=world.headers("student"))
    # one run's answer also names its mission's yard (the console asks for it beside the mission)
    assert again.json() == {**run, "yard_id": world.ids["mini"]}


async def test_one_driving_run_per_rover(
    app: FastAPI, client: httpx.AsyncClient, world: World
) -> None:
    before = await fingerprint(app)
    for role in ("student", "teacher", "admin"):
        busy = await client.post(
            f"/api/missions/{world.ids['M']}/runs", headers=world.headers(role)
        )
        assert busy.status_code == 409, (role, busy.text)
    assert await fingerprint(app) == before


async def test_racing_starts_let_one_win(
    app: FastAPI, client: httpx.AsyncClient, world: World
) -> None:
    path = f"/api/missions/{world.ids['M_idle']}/runs"
    replies = await asyncio.gather(
        *(client.post(path, headers=world.headers(role)) for role in ("student", "teacher") * 3)
    )
    codes = sorted(r.status_code for r in replies)
    assert codes == [201, 409, 409, 409, 409, 409], [r.text for r in replies]
    active = await client.get(
        f"/api/runs?mission_id={world.ids['M_idle']}&status=active", headers=world.headers("admin")
    )
    assert active.json()["total"] == 1


async def test_a_teacher_takes_over(app: FastAPI, client: httpx.AsyncClient, world: World) -> None:
    refused = await client.post(
        f"/api/missions/{world.ids['M']}/runs",
        json={"take_over": True},
        headers=world.headers("student"),
    )
    assert refused.status_code == 403
    taken = await client.post(
        f"/api/missions/{world.ids['M']}/runs",
        json={"take_over": True},
        headers=world.headers("teacher"),
    )
    assert taken.status_code == 201, taken.text
    assert taken.json()["user_id"] == world.ids["teacher"]
    old = (await client.get(f"/api/runs/{world.ids['X']}", headers=world.headers("student"))).json()
    assert old["status"] == "taken_over" and old["ended_at"] is not None
    new_id = taken.json()["id"]
    assert await _access(app, world, "teacher", new_id) is RunAccess.driver
    assert await _access(app, world, "student", "X") is RunAccess.driver
    assert await _access(app, world, "admin", new_id) is RunAccess.teacher
    assert await _access(app, world, "observer", new_id) is RunAccess.observer
    # the student's run is over: it cannot be ended again
    end = await client.post(f"/api/runs/{world.ids['X']}/end", headers=world.headers("student"))
    assert end.status_code == 409


async def test_take_over_of_a_free_rover_just_starts(
    client: httpx.AsyncClient, world: World
) -> None:
    reply = await client.post(
        f"/api/missions/{world.ids['M_idle']}/runs",
        json={"take_over": True},
        headers=world.headers("teacher"),
    )
    assert reply.status_code == 201
    runs = await client.get("/api/runs?status=taken_over", headers=world.headers("admin"))
    assert runs.json()["total"] == 0


async def test_ending_frees_the_rover(client: httpx.AsyncClient, world: World) -> None:
    end = await client.post(f"/api/runs/{world.ids['X']}/end", headers=world.headers("student"))
    assert end.status_code == 200
    assert end.json()["status"] == "ended" and end.json()["ended_at"] is not None
    twice = await client.post(f"/api/runs/{world.ids['X']}/end", headers=world.headers("teacher"))
    assert twice.status_code == 409
    start = await client.post(
        f"/api/missions/{world.ids['M']}/runs", headers=world.headers("student")
    )
    assert start.status_code == 201


@pytest.mark.parametrize("role", ["student", "teacher"])  # (the driver's own end; another's)
async def test_a_session_that_holds_the_run_sees_it_ended(
    app: FastAPI, world: World, role: str
) -> None:
    async with runtime_of(app).db.transaction() as session:
        held = await session.get(Run, world.ids["X"])
        assert held is not None and held.status is RunStatus.active
        ended = await end_run(session, world.user(role), world.ids["X"])
        assert held.status is RunStatus.ended and held.ended_at == ended.ended_at


async def test_an_end_makes_no_orm_session_to_find_the_run_in(app: FastAPI, world: World) -> None:
    """A unit of work makes its ORM session on the ORM's first use: one that has made none
    holds no run, and is not given a session to look in."""
    ended_at = utcnow()
    row = SimpleNamespace(
        id=world.ids["X"],
        mission_id=world.ids["M"],
        rover_id=world.ids["R"],
        user_id=world.ids["student"],
        started_at=ended_at,
        rover_name="R",
    )
    async with runtime_of(app).db.transaction() as session:
        assert isinstance(session, KeptGreenletSession)
        ended = _ended(session, row, "student", ended_at, None)
        assert ended.status is RunStatus.ended and ended.id == world.ids["X"]
        assert session.orm_session() is None


async def test_access_of_each_role(app: FastAPI, world: World) -> None:
    assert await _access(app, world, "student", "X") is RunAccess.driver
    assert await _access(app, world, "teacher", "X") is RunAccess.teacher
    assert await _access(app, world, "admin", "Z") is RunAccess.teacher
    assert await _access(app, world, "observer", "X") is RunAccess.observer
    for role, run in [
        ("student", "Y"),
        ("observer", "Y"),
        ("teacher2", "X"),
        ("owner", "X"),
        ("teacher", "Z"),
    ]:
        with pytest.raises(NotFound):
            await _access(app, world, role, run)
    with pytest.raises(NotFound):
        await _access(app, world, "admin", 99999)


async def test_teamsim_runs_share_no_rover(client: httpx.AsyncClient, world: World) -> None:
    mission = await client.post(
        "/api/missions",
        json=mission_body(world.ids["main"], None, [world.ids["A"]]),
        headers=world.headers("teacher"),
    )
    path = f"/api/missions/{mission.json()['id']}/runs"
    first = await client.post(path, headers=world.headers("student"))
    second = await client.post(path, headers=world.headers("teacher"))
    assert first.status_code == second.status_code == 201
    assert first.json()["rover_id"] is None


async def test_run_list_filters(client: httpx.AsyncClient, world: World) -> None:
    reply = await client.get(
        f"/api/runs?mission_id={world.ids['M2']}", headers=world.headers("teacher")
    )
    assert [r["id"] for r in reply.json()["items"]] == [world.ids["Y"]]
    for query in ("status=running", "mission_id=abc", "mission_id=0"):
        bad = await client.get(f"/api/runs?{query}", headers=world.headers("teacher"))
        assert bad.status_code == 422, query


@pytest.mark.parametrize("body", [{"take_over": "please"}, {"driver": 3}, [True]])
async def test_bad_start_bodies(
    app: FastAPI, client: httpx.AsyncClient, world: World, body: object
) -> None:
    before = await fingerprint(app)
    reply = await client.post(
        f"/api/missions/{world.ids['M_idle']}/runs", json=body, headers=world.headers("teacher")
    )
    assert reply.status_code == 422
    assert await fingerprint(app) == before


@pytest.mark.parametrize("role", ["student", "observer"])
def test_a_students_runs_are_read_by_index_not_by_a_scan_of_every_run(role: str) -> None:
    """A student's (or an observer's) runs list polls: it reads their own runs and those of
    the missions they observe by the indexes on `user_id` and `mission_id`, never a scan of
    every run of every school (which the page and its count each did)."""
    import sqlite3

    from sqlalchemy import create_engine
    from sqlalchemy.dialects import sqlite

    from server.accounts.models import Role
    from server.models import Base
    from server.runs.models import RunStatus
    from server.runs.repository import _runs

    engine = create_engine("sqlite://")
    with engine.connect() as connection:
        Base.metadata.create_all(connection)
        db: sqlite3.Connection = connection.connection.dbapi_connection  # type: ignore[assignment]
        for by_mission, status in ((False, None), (True, RunStatus.active)):
            for statement in _runs(Role(role), by_mission, status):
                sql = str(statement.compile(dialect=sqlite.dialect()))
                args = [1] * sql.count("?")
                plan = [row[-1] for row in db.execute(f"EXPLAIN QUERY PLAN {sql}", args)]
                assert not any(step.startswith("SCAN runs") for step in plan), plan
                if not by_mission:
                    assert any("ix_runs_user_id" in step for step in plan), plan
    engine.dispose()
