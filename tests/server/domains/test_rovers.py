"""Rovers: tokens shown once and stored hashed, who may register, removal, the CLI."""

from __future__ import annotations

from pathlib import Path

import httpx
import pytest
from fastapi import FastAPI

from server.cli import main
from server.core.security import token_digest
from server.rovers.errors import BadRoverToken
from server.rovers.models import Rover
from server.rovers.service import authenticate_rover
from server.runtime import runtime_of
from tests.server.domains.conftest import World, fingerprint

PUBLIC_FIELDS = {
    "id", "name", "yard_id", "school_id", "owner_id", "created_at", "last_seen_at", "online",
}  # fmt: skip


async def _authenticate(app: FastAPI, token: str) -> Rover:
    async with runtime_of(app).db.transaction() as session:
        return await authenticate_rover(session, token)


async def test_the_token_is_shown_once_and_stored_hashed(
    app: FastAPI, client: httpx.AsyncClient, world: World
) -> None:
    reply = await client.post(
        "/api/rovers",
        json={"name": "curiosity", "yard_id": world.ids["main"]},
        headers=world.headers("teacher"),
    )
    assert reply.status_code == 201, reply.text
    body = reply.json()
    token = body.pop("token")
    assert set(body) == PUBLIC_FIELDS
    assert body["owner_id"] == world.ids["teacher"] and body["school_id"] == 1
    later = await client.get(f"/api/rovers/{body['id']}", headers=world.headers("teacher"))
    assert set(later.json()) == PUBLIC_FIELDS
    async with runtime_of(app).db.transaction() as session:
        stored = await session.get(Rover, body["id"])
        assert stored is not None
        assert stored.token_hash == token_digest(token) != token
    rover = await _authenticate(app, token)
    assert rover.id == body["id"] and rover.last_seen_at is not None
    with pytest.raises(BadRoverToken) as refused:
        await _authenticate(app, token + "x")
    assert refused.value.status_code == 401


async def test_rotation_retires_the_old_token(
    app: FastAPI, client: httpx.AsyncClient, world: World
) -> None:
    first = await client.post(
        f"/api/rovers/{world.ids['R']}/token", headers=world.headers("teacher")
    )
    second = await client.post(
        f"/api/rovers/{world.ids['R']}/token", headers=world.headers("admin")
    )
    assert first.status_code == second.status_code == 200
    with pytest.raises(BadRoverToken):
        await _authenticate(app, first.json()["token"])
    assert (await _authenticate(app, second.json()["token"])).id == world.ids["R"]


async def test_a_rover_token_opens_no_api(client: httpx.AsyncClient, world: World) -> None:
    token = (
        await client.post(f"/api/rovers/{world.ids['R']}/token", headers=world.headers("teacher"))
    ).json()["token"]
    reply = await client.get("/api/me", headers={"Authorization": f"Bearer {token}"})
    assert reply.status_code == 401


async def test_names_are_unique_per_school(
    app: FastAPI, client: httpx.AsyncClient, world: World
) -> None:
    before = await fingerprint(app)
    body = {"name": "R", "yard_id": world.ids["mini"]}
    assert (
        await client.post("/api/rovers", json=body, headers=world.headers("admin"))
    ).status_code == 409
    assert await fingerprint(app) == before
    other = await client.post("/api/rovers", json=body, headers=world.headers("teacher2"))
    assert other.status_code == 201


@pytest.mark.parametrize(
    ("body", "field"),
    [
        ({"name": "has space", "yard_id": 1}, "name"),
        ({"name": "", "yard_id": 1}, "name"),
        ({"name": "x" * 65, "yard_id": 1}, "name"),
        ({"name": "ok", "yard_id": "one"}, "yard_id"),
        ({"name": "ok"}, "yard_id"),
        ({"name": "ok", "yard_id": 99999}, "yard_id"),
        ({"name": "ok", "yard_id": 1, "token": "mine"}, "token"),
    ],
)
async def test_bad_rover_bodies_name_the_field(
    app: FastAPI, client: httpx.AsyncClient, world: World, body: dict, field: str
) -> None:
    before = await fingerprint(app)
    reply = await client.post("/api/rovers", json=body, headers=world.headers("teacher"))
    assert reply.status_code == 422
    assert any(err["loc"][-1] == field for err in reply.json()["detail"]), reply.text
    assert await fingerprint(app) == before


async def test_another_schools_yard_is_refused(client: httpx.AsyncClient, world: World) -> None:
    reply = await client.post(
        "/api/rovers",
        json={"name": "visitor", "yard_id": world.ids["hall1"]},
        headers=world.headers("teacher2"),
    )
    assert reply.status_code == 422
    assert reply.json()["detail"][0]["loc"] == ["body", "yard_id"]


async def test_an_allowed_student_owns_their_rovers(
    client: httpx.AsyncClient, world: World
) -> None:
    mine = await client.post(
        "/api/rovers",
        json={"name": "my-bot", "yard_id": world.ids["mini"]},
        headers=world.headers("owner"),
    )
    assert mine.status_code == 201
    assert mine.json()["owner_id"] == world.ids["owner"]
    listed = await client.get("/api/rovers", headers=world.headers("owner"))
    assert {r["id"] for r in listed.json()["items"]} == {world.ids["RO"], mine.json()["id"]}
    # the teacher withdraws the permission: the student still sees, no longer changes
    await client.patch(
        f"/api/users/{world.ids['owner']}",
        json={"may_own_rovers": False},
        headers=world.headers("teacher"),
    )
    refused = await client.delete(f"/api/rovers/{world.ids['RO']}", headers=world.headers("owner"))
    assert refused.status_code == 403
    again = await client.post(
        "/api/rovers",
        json={"name": "my-bot-2", "yard_id": world.ids["mini"]},
        headers=world.headers("owner"),
    )
    assert again.status_code == 403


async def test_a_driven_rover_is_not_deleted(client: httpx.AsyncClient, world: World) -> None:
    rover = f"/api/rovers/{world.ids['R']}"
    assert (await client.delete(rover, headers=world.headers("teacher"))).status_code == 409
    ended = await client.post(f"/api/runs/{world.ids['X']}/end", headers=world.headers("student"))
    assert ended.status_code == 200
    assert (await client.delete(rover, headers=world.headers("teacher"))).status_code == 204
    assert (await client.get(rover, headers=world.headers("teacher"))).status_code == 404
    mission = await client.get(f"/api/missions/{world.ids['M']}", headers=world.headers("teacher"))
    assert mission.json()["rover_id"] is None
    run = await client.get(f"/api/runs/{world.ids['X']}", headers=world.headers("teacher"))
    assert run.json()["rover_id"] is None and run.json()["status"] == "ended"
    # a teleop mission without a rover cannot start
    start = await client.post(
        f"/api/missions/{world.ids['M']}/runs", headers=world.headers("student")
    )
    assert start.status_code == 409


def test_cli_registers_a_rover_and_prints_its_token_once(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setenv("MARSYARD_DATA_DIR", str(tmp_path / "data"))
    monkeypatch.setenv("MARSYARD_SQLITE_SYNCHRONOUS", "NORMAL")
    assert main(["rover", "register", "spirit", "--yard", "mini"]) == 0
    out = capsys.readouterr().out.strip().splitlines()
    assert out[0].startswith("registered rover spirit (id 1,")
    token = out[-1]
    assert len(token) >= 40
    with pytest.raises(SystemExit, match="already exists"):
        main(["rover", "register", "spirit", "--yard", "mini"])
    with pytest.raises(SystemExit, match=r"no yard 'moon' \(yards: main, mini\)"):
        main(["rover", "register", "opportunity", "--yard", "moon"])
    assert "token" not in capsys.readouterr().out
