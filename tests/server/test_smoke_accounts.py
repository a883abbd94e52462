"""The accounts basics a teacher relies on first: log in, see yourself, create a student."""

from __future__ import annotations

import httpx

from tests.server.conftest import MakeActor


async def test_token_login_and_me(client: httpx.AsyncClient, make_actor: MakeActor) -> None:
    teacher = await make_actor("teacher")
    reply = await client.post(
        "/api/auth/token", data={"username": teacher.user.username, "password": teacher.password}
    )
    assert reply.status_code == 200
    body = reply.json()
    assert body["token_type"] == "bearer"
    me = await client.get("/api/me", headers={"Authorization": f"Bearer {body['access_token']}"})
    assert me.status_code == 200
    assert me.json()["username"] == teacher.user.username
    assert me.json()["role"] == "teacher"


async def test_teacher_creates_student_not_teacher(
    client: httpx.AsyncClient, make_actor: MakeActor
) -> None:
    teacher = await make_actor("teacher")
    created = await client.post(
        "/api/users",
        json={"username": "newstudent", "password": "long-enough", "role": "student"},
        headers=teacher.headers,
    )
    assert created.status_code == 201, created.text
    assert created.json()["school_id"] == teacher.user.school_id
    refused = await client.post(
        "/api/users",
        json={"username": "newteacher", "password": "long-enough", "role": "teacher"},
        headers=teacher.headers,
    )
    assert refused.status_code == 403
    listed = await client.get("/api/users", headers=teacher.headers)
    assert {u["username"] for u in listed.json()["items"]} >= {"newstudent"}
    assert "newteacher" not in {u["username"] for u in listed.json()["items"]}
