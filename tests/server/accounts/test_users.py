"""Users and schools: who may create, see, change and delete whom; bad input."""

from __future__ import annotations

import httpx
import pytest

from tests.server.conftest import MakeActor

# runs on PostgreSQL and the Redis bus too: `pytest --backend=postgres-redis`
pytestmark = pytest.mark.backends


async def test_admin_creates_school_and_teacher_in_it(
    client: httpx.AsyncClient, make_actor: MakeActor
) -> None:
    admin = await make_actor("admin")
    school = await client.post("/api/schools", json={"name": "Zia Middle"}, headers=admin.headers)
    assert school.status_code == 201
    school_id = school.json()["id"]
    dup = await client.post("/api/schools", json={"name": "Zia Middle"}, headers=admin.headers)
    assert dup.status_code == 409
    teacher = await client.post(
        "/api/users",
        json={
            "username": "ziateacher",
            "password": "long-enough",
            "role": "teacher",
            "school_id": school_id,
            "display_name": "Ms Zia",
        },
        headers=admin.headers,
    )
    assert teacher.status_code == 201
    assert teacher.json()["school_id"] == school_id
    assert teacher.json()["display_name"] == "Ms Zia"
    assert "password" not in teacher.json() and "password_hash" not in teacher.json()


async def test_teacher_cannot_create_in_other_school_or_missing_school(
    client: httpx.AsyncClient, make_actor: MakeActor
) -> None:
    admin = await make_actor("admin")
    teacher = await make_actor("teacher")
    other = await client.post("/api/schools", json={"name": "Other"}, headers=admin.headers)
    body = {"username": "stray", "password": "long-enough", "role": "student"}
    elsewhere = await client.post(
        "/api/users", json={**body, "school_id": other.json()["id"]}, headers=teacher.headers
    )
    assert elsewhere.status_code == 403
    missing = await client.post(
        "/api/users", json={**body, "school_id": 9999}, headers=admin.headers
    )
    assert missing.status_code == 404
    listed = await client.get("/api/users", headers=admin.headers)
    assert "stray" not in {u["username"] for u in listed.json()["items"]}


async def test_duplicate_username_is_409(client: httpx.AsyncClient, make_actor: MakeActor) -> None:
    teacher = await make_actor("teacher")
    body = {"username": "twin", "password": "long-enough", "role": "student"}
    assert (await client.post("/api/users", json=body, headers=teacher.headers)).status_code == 201
    again = await client.post("/api/users", json=body, headers=teacher.headers)
    assert again.status_code == 409
    assert again.json()["detail"] == "Username already exists"


@pytest.mark.parametrize(
    ("body", "field"),
    [
        ({"username": "ab", "password": "long-enough", "role": "student"}, "username"),
        ({"username": "bad name", "password": "long-enough", "role": "student"}, "username"),
        ({"username": "okname", "password": "short", "role": "student"}, "password"),
        ({"username": "okname", "password": "long-enough", "role": "pilot"}, "role"),
        ({"username": "okname", "password": "long-enough"}, "role"),
        ({"username": "okname", "password": "long-enough", "role": "student", "x": 1}, "x"),
        (
            {"username": "okname", "password": "long-enough", "role": "student", "school_id": 0},
            "school_id",
        ),
    ],
)
async def test_bad_user_input_names_the_field(
    client: httpx.AsyncClient, make_actor: MakeActor, body: dict[str, object], field: str
) -> None:
    teacher = await make_actor("teacher")
    reply = await client.post("/api/users", json=body, headers=teacher.headers)
    assert reply.status_code == 422
    assert field in {err["loc"][-1] for err in reply.json()["detail"]}


async def test_students_see_only_themselves(
    client: httpx.AsyncClient, make_actor: MakeActor
) -> None:
    alice = await make_actor("student")
    bob = await make_actor("student")
    listed = await client.get("/api/users", headers=alice.headers)
    assert [u["id"] for u in listed.json()["items"]] == [alice.id]
    assert listed.json()["total"] == 1
    assert (await client.get(f"/api/users/{bob.id}", headers=alice.headers)).status_code == 404
    assert (await client.get(f"/api/users/{alice.id}", headers=alice.headers)).status_code == 200


async def test_teacher_sees_own_school_only(
    client: httpx.AsyncClient, make_actor: MakeActor
) -> None:
    admin = await make_actor("admin")
    school = await client.post("/api/schools", json={"name": "Far Away"}, headers=admin.headers)
    far = await make_actor("student", school_id=school.json()["id"])
    teacher = await make_actor("teacher")
    assert (await client.get(f"/api/users/{far.id}", headers=teacher.headers)).status_code == 404
    listed = await client.get("/api/users?limit=500", headers=teacher.headers)
    assert far.id not in {u["id"] for u in listed.json()["items"]}
    # a teacher editing a student of another school: 404, and nothing changed
    patch = await client.patch(
        f"/api/users/{far.id}", json={"display_name": "hacked"}, headers=teacher.headers
    )
    assert patch.status_code == 404
    seen = await client.get(f"/api/users/{far.id}", headers=admin.headers)
    assert seen.json()["display_name"] != "hacked"


async def test_self_service_and_its_limits(
    client: httpx.AsyncClient, make_actor: MakeActor
) -> None:
    student = await make_actor("student")
    renamed = await client.patch(
        f"/api/users/{student.id}", json={"display_name": "Ada"}, headers=student.headers
    )
    assert renamed.status_code == 200 and renamed.json()["display_name"] == "Ada"
    for change in ({"role": "teacher"}, {"may_own_rovers": True}, {"is_active": False}):
        refused = await client.patch(
            f"/api/users/{student.id}", json=change, headers=student.headers
        )
        assert refused.status_code == 403, change
    me = await client.get("/api/me", headers=student.headers)
    assert me.json()["role"] == "student" and me.json()["may_own_rovers"] is False


async def test_teacher_manages_students_but_not_teachers(
    client: httpx.AsyncClient, make_actor: MakeActor
) -> None:
    teacher = await make_actor("teacher")
    colleague = await make_actor("teacher")
    student = await make_actor("student")
    allowed = await client.patch(
        f"/api/users/{student.id}", json={"may_own_rovers": True}, headers=teacher.headers
    )
    assert allowed.status_code == 200 and allowed.json()["may_own_rovers"] is True
    promote = await client.patch(
        f"/api/users/{student.id}", json={"role": "teacher"}, headers=teacher.headers
    )
    assert promote.status_code == 403
    colleague_edit = await client.patch(
        f"/api/users/{colleague.id}", json={"display_name": "x"}, headers=teacher.headers
    )
    assert colleague_edit.status_code == 403
    assert (
        await client.delete(f"/api/users/{colleague.id}", headers=teacher.headers)
    ).status_code == 403
    assert (
        await client.delete(f"/api/users/{student.id}", headers=teacher.headers)
    ).status_code == 204
    assert (
        await client.get(f"/api/users/{student.id}", headers=teacher.headers)
    ).status_code == 404


async def test_password_reset_by_teacher_works_and_revokes_old_tokens(
    client: httpx.AsyncClient, make_actor: MakeActor
) -> None:
    teacher = await make_actor("teacher")
    student = await make_actor("student")
    reset = await client.patch(
        f"/api/users/{student.id}", json={"password": "brand-new-pass"}, headers=teacher.headers
    )
    assert reset.status_code == 200
    assert (await client.get("/api/me", headers=student.headers)).status_code == 401
    login = await client.post(
        "/api/auth/token", data={"username": student.user.username, "password": "brand-new-pass"}
    )
    assert login.status_code == 200


async def test_pagination(client: httpx.AsyncClient, make_actor: MakeActor) -> None:
    admin = await make_actor("admin")
    for _ in range(4):
        await make_actor("student")
    page = await client.get("/api/users?offset=1&limit=2", headers=admin.headers)
    body = page.json()
    assert body["offset"] == 1 and body["limit"] == 2 and len(body["items"]) == 2
    assert body["total"] == 5
    bad = await client.get("/api/users?limit=0", headers=admin.headers)
    assert bad.status_code == 422 and bad.json()["detail"][0]["loc"] == ["query", "limit"]


async def test_unknown_ids_and_bad_ids(client: httpx.AsyncClient, make_actor: MakeActor) -> None:
    admin = await make_actor("admin")
    assert (await client.get("/api/users/424242", headers=admin.headers)).status_code == 404
    assert (await client.get("/api/users/abc", headers=admin.headers)).status_code == 422
    assert (await client.get("/api/schools/424242", headers=admin.headers)).status_code == 404


async def test_anonymous_gets_401(client: httpx.AsyncClient) -> None:
    for method, path in (("GET", "/api/me"), ("GET", "/api/users"), ("POST", "/api/schools")):
        reply = await client.request(method, path, json={"name": "x"})
        assert reply.status_code == 401, (method, path)
