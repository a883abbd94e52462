"""A class list at once with generated passwords, and password resets by a teacher."""

from __future__ import annotations

import httpx
import pytest

from tests.server.conftest import MakeActor

# runs on PostgreSQL and the Redis bus too: `pytest --backend=postgres-redis`
pytestmark = pytest.mark.backends


async def _login(client: httpx.AsyncClient, username: str, password: str) -> int:
    answer = await client.post("/api/auth/token", data={"username": username, "password": password})
    return answer.status_code


async def test_teacher_adds_a_class_list_and_each_logs_in_with_the_generated_password(
    client: httpx.AsyncClient, make_actor: MakeActor
) -> None:
    teacher = await make_actor("teacher")
    klass = await client.post("/api/classes", json={"name": "5B"}, headers=teacher.headers)
    people = [{"username": f"kid{i}", "display_name": f"Kid {i}"} for i in range(25)]
    answer = await client.post(
        "/api/users/bulk",
        json={"people": people, "class_id": klass.json()["id"]},
        headers=teacher.headers,
    )
    assert answer.status_code == 201, answer.text
    items = answer.json()["items"]
    assert [item["user"]["username"] for item in items] == [p["username"] for p in people]
    assert items[3]["user"]["display_name"] == "Kid 3"
    assert all(item["user"]["role"] == "student" for item in items)
    passwords = [item["password"] for item in items]
    assert len(set(passwords)) == 25 and all(len(p) >= 12 for p in passwords)
    assert await _login(client, "kid7", passwords[7]) == 200
    members = await client.get(
        f"/api/classes/{klass.json()['id']}/members", headers=teacher.headers
    )
    assert members.json()["total"] == 25


async def test_one_taken_or_repeated_name_refuses_the_whole_list_naming_each(
    client: httpx.AsyncClient, make_actor: MakeActor
) -> None:
    teacher = await make_actor("teacher", username="msgray")
    people = [{"username": "ana"}, {"username": "msgray"}, {"username": "Ana"}]
    answer = await client.post("/api/users/bulk", json={"people": people}, headers=teacher.headers)
    assert answer.status_code == 422
    messages = {tuple(d["loc"]): d["msg"] for d in answer.json()["detail"]}
    assert "already taken" in messages[("body", "people", 1, "username")]
    assert "appears twice" in messages[("body", "people", 2, "username")]
    users = await client.get("/api/users", headers=teacher.headers)
    assert "ana" not in {u["username"] for u in users.json()["items"]}


async def test_a_bad_username_is_named_and_lists_are_bounded(
    client: httpx.AsyncClient, make_actor: MakeActor
) -> None:
    teacher = await make_actor("teacher")
    bad = await client.post(
        "/api/users/bulk", json={"people": [{"username": "no spaces"}]}, headers=teacher.headers
    )
    assert bad.status_code == 422
    assert bad.json()["detail"][0]["loc"][-3:] == ["people", 0, "username"]
    many = [{"username": f"kid{i}"} for i in range(101)]
    too_many = await client.post("/api/users/bulk", json={"people": many}, headers=teacher.headers)
    assert too_many.status_code == 422


async def test_teachers_may_not_bulk_create_teachers_nor_into_another_schools_class(
    client: httpx.AsyncClient, make_actor: MakeActor
) -> None:
    admin = await make_actor("admin")
    teacher = await make_actor("teacher")
    other = await client.post("/api/schools", json={"name": "Elsewhere"}, headers=admin.headers)
    teacher2 = await make_actor("teacher", school_id=other.json()["id"])
    theirs = await client.post("/api/classes", json={"name": "Theirs"}, headers=teacher2.headers)
    body = {"people": [{"username": "sneaky"}], "role": "teacher"}
    assert (
        await client.post("/api/users/bulk", json=body, headers=teacher.headers)
    ).status_code == 403
    body = {"people": [{"username": "sneaky"}], "class_id": theirs.json()["id"]}
    assert (
        await client.post("/api/users/bulk", json=body, headers=teacher.headers)
    ).status_code == 404
    users = await client.get("/api/users", headers=admin.headers)
    assert "sneaky" not in {u["username"] for u in users.json()["items"]}


async def test_reset_gives_a_new_generated_password_and_ends_the_old_one(
    client: httpx.AsyncClient, make_actor: MakeActor
) -> None:
    teacher = await make_actor("teacher")
    student = await make_actor("student")
    answer = await client.post(f"/api/users/{student.id}/password", headers=teacher.headers)
    assert answer.status_code == 200, answer.text
    fresh = answer.json()["password"]
    assert answer.json()["user"]["id"] == student.id
    assert await _login(client, student.user.username, student.password) == 401
    assert await _login(client, student.user.username, fresh) == 200
    # the student's old token stopped working
    assert (await client.get("/api/me", headers=student.headers)).status_code == 401


async def test_reset_only_within_ones_school_and_never_a_fellow_teacher(
    client: httpx.AsyncClient, make_actor: MakeActor
) -> None:
    admin = await make_actor("admin")
    teacher = await make_actor("teacher")
    colleague = await make_actor("teacher")
    other = await client.post("/api/schools", json={"name": "Far away"}, headers=admin.headers)
    stranger = await make_actor("student", school_id=other.json()["id"])
    student = await make_actor("student")
    path = "/api/users/{}/password"
    assert (await client.post(path.format(stranger.id), headers=teacher.headers)).status_code == 404
    assert (
        await client.post(path.format(colleague.id), headers=teacher.headers)
    ).status_code == 403
    assert (await client.post(path.format(teacher.id), headers=student.headers)).status_code == 404
    assert (await client.post(path.format(student.id), headers=student.headers)).status_code == 403
    assert (await client.post(path.format(99999), headers=admin.headers)).status_code == 404
    assert await _login(client, stranger.user.username, stranger.password) == 200
