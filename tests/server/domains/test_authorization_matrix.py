"""Every endpoint of the API times every role: the status, no leak, no change on refusal.

The table is the specification: one row per endpoint (method, route, its arguments from the
world of `conftest.py`, a body) with the status each role gets. A new endpoint is a new row;
`test_every_api_route_has_a_row` fails for a route of the app without one. For every read and
every refused change the whole database (but sessions and failed logins) must be unchanged;
for lists, the ids returned must be exactly the ones the role may see.

Roles: admin, teacher (school 1), student (class A, drives run X on mission M), owner (a
student of school 1 allowed to own rovers), observer (school 2, class O observes M),
teacher2 (a teacher of school 2), anon (no credentials).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import httpx
import pytest
from fastapi import FastAPI

from server.app import create_app
from tests.server.domains.conftest import ROLES, World, fingerprint, mission_body

Expect = int | tuple[int, ...]  # a status, or any of several (where the contract leaves it open)
Body = dict[str, Any] | Callable[[World, str], dict[str, Any]] | None


def ex(default: Expect, **by_role: Expect) -> dict[str, Expect]:
    """Statuses by role: `default` for each role not named, 401 for anon unless named."""
    statuses: dict[str, Expect] = dict.fromkeys(ROLES, default)
    statuses["anon"] = 401
    statuses.update(by_role)
    return statuses


@dataclass(frozen=True)
class Row:
    method: str
    route: str
    expect: dict[str, Expect]
    # route parameter -> world name (or the value itself, for a parameter that is no id)
    args: dict[str, str] = field(default_factory=dict)
    body: Body = None
    form: bool = False
    # for lists: role -> names (in the world) of exactly the items it sees
    sees: dict[str, set[str]] | None = None
    id_key: str = "id"

    def path(self, world: World) -> str:
        values = {param: world.ids.get(name, name) for param, name in self.args.items()}
        return self.route.format(**values)

    @property
    def label(self) -> str:
        args = ",".join(f"{k}={v}" for k, v in self.args.items())
        return f"{self.method} {self.route}" + (f"[{args}]" if args else "")


def own_credentials(world: World, role: str) -> dict[str, Any]:
    if role == "anon":
        return {"username": "nobody", "password": "wrong-password"}
    actor = world.actors[role]
    return {"username": actor.user.username, "password": actor.password}


def yard_document(world: World, role: str) -> dict[str, Any]:
    from localization.yard import load_yard

    return load_yard("mini").to_dict() | {"name": "new-yard", "title": "New yard"}


def teamsim_mission(world: World, role: str) -> dict[str, Any]:
    return mission_body(world.ids["mini"], None, [], title="Team exploration")


SCHOOL1 = {"admin", "teacher", "student", "student2", "owner"}
SCHOOL2 = {"teacher2", "observer", "student3"}
SCHOOL1_ROVERS = {"R", "R2", "R_idle", "RO"}
SCHOOL1_MISSIONS = {"M", "M2", "M_idle", "MO"}
ALL_RUNS = {"X", "Y", "Z"}
OK2XX = (200, 201, 202, 204)

ROWS: list[Row] = [
    # --- accounts -------------------------------------------------------------------------
    Row("POST", "/api/auth/token", ex(200, anon=401), body=own_credentials, form=True),
    Row("POST", "/api/auth/login", ex(200, anon=401), body=own_credentials),
    Row("POST", "/api/auth/logout", ex(204)),
    Row("GET", "/api/me", ex(200)),
    Row("POST", "/api/schools", ex(403, admin=201), body={"name": "Third School"}),
    Row(
        "GET",
        "/api/schools",
        ex(200),
        sees={
            "admin": {"school1", "school2"},
            **{role: {"school1"} for role in ("teacher", "student", "owner")},
            **{role: {"school2"} for role in ("teacher2", "observer")},
        },
    ),
    Row(
        "GET",
        "/api/schools/{school_id}",
        ex(404, admin=200, teacher2=200, observer=200),
        args={"school_id": "school2"},
    ),
    Row(
        "POST",
        "/api/users",
        ex(403, admin=201, teacher=201, teacher2=201),
        body={"username": "newkid", "password": "long-enough-pw", "role": "student"},
    ),
    Row(
        "GET",
        "/api/users",
        ex(200),
        sees={
            "admin": SCHOOL1 | SCHOOL2,
            "teacher": SCHOOL1,
            "student": {"student"},
            "owner": {"owner"},
            "observer": {"observer"},
            "teacher2": SCHOOL2,
        },
    ),
    Row(
        "GET",
        "/api/users/{user_id}",
        ex(404, admin=200, teacher=200, student=200),
        args={"user_id": "student"},
    ),
    Row(
        "PATCH",
        "/api/users/{user_id}",
        ex(404, admin=200, teacher=200, student=200),
        args={"user_id": "student"},
        body={"display_name": "Renamed"},
    ),
    Row(
        "POST",
        "/api/users/bulk",
        ex(403, admin=201, teacher=201, teacher2=201),
        body={"people": [{"username": "bulkkid1"}, {"username": "bulkkid2"}]},
    ),
    Row(
        "POST",
        "/api/users/bulk",
        ex(403, admin=201, teacher=201, teacher2=404),  # class A is school 1's
        args={},
        body=lambda world, role: {"people": [{"username": "bulkkid3"}], "class_id": world.ids["A"]},
    ),
    Row(
        "POST",
        "/api/users/{user_id}/password",
        ex(404, admin=200, teacher=200, student=403),
        args={"user_id": "student"},
    ),
    Row(
        "DELETE",
        "/api/users/{user_id}",
        ex(404, admin=204, teacher=204),
        args={"user_id": "student2"},
    ),
    # --- classes --------------------------------------------------------------------------
    Row(
        "POST",
        "/api/classes",
        ex(403, admin=201, teacher=201, teacher2=201),
        body={"name": "New class"},
    ),
    Row(
        "GET",
        "/api/classes",
        ex(200),
        sees={
            "admin": {"A", "B", "O", "C2"},
            "teacher": {"A", "B"},
            "student": {"A"},
            "owner": set(),
            "observer": {"O"},
            "teacher2": {"O", "C2"},
        },
    ),
    Row(
        "GET",
        "/api/classes/{class_id}",
        ex(404, admin=200, teacher=200, student=200),
        args={"class_id": "A"},
    ),
    Row(
        "POST",
        "/api/classes/{class_id}/members",
        ex(404, admin=201, teacher=201, student=403),
        args={"class_id": "A"},
        body=lambda world, role: {"user_id": world.ids["student2"]},
    ),
    Row(
        "GET",
        "/api/classes/{class_id}/members",
        ex(404, admin=200, teacher=200, student=200),
        args={"class_id": "A"},
        sees={role: {"student"} for role in ("admin", "teacher", "student")},
        id_key="user_id",
    ),
    Row(
        "DELETE",
        "/api/classes/{class_id}/members/{user_id}",
        ex(404, admin=204, teacher=204, student=403),
        args={"class_id": "A", "user_id": "student"},
    ),
    # --- yards ----------------------------------------------------------------------------
    Row(
        "GET",
        "/api/yards",
        ex(200),
        sees={
            **{
                role: {"mini", "main", "hall1"} for role in ("admin", "teacher", "student", "owner")
            },
            **{role: {"mini", "main"} for role in ("teacher2", "observer")},
        },
    ),
    Row(
        "GET",
        "/api/yards/{yard_id}",
        ex(200, teacher2=404, observer=404),
        args={"yard_id": "hall1"},
    ),
    Row("POST", "/api/yards", ex(403, admin=201), body=yard_document),
    # --- rovers ---------------------------------------------------------------------------
    Row(
        "POST",
        "/api/rovers",
        ex(403, admin=201, teacher=201, teacher2=201, owner=201),
        body=lambda world, role: {"name": "new-rover", "yard_id": world.ids["mini"]},
    ),
    Row(
        "GET",
        "/api/rovers",
        ex(200),
        sees={
            "admin": SCHOOL1_ROVERS | {"R_2"},
            "teacher": SCHOOL1_ROVERS,
            "student": set(),
            "owner": {"RO"},
            "observer": set(),
            "teacher2": {"R_2"},
        },
    ),
    Row("GET", "/api/rovers/{rover_id}", ex(404, admin=200, teacher=200), args={"rover_id": "R"}),
    Row(
        "GET",
        "/api/rovers/{rover_id}",
        ex(404, admin=200, teacher=200, owner=200),
        args={"rover_id": "RO"},
    ),
    Row(
        "POST",
        "/api/rovers/{rover_id}/token",
        ex(404, admin=200, teacher=200),
        args={"rover_id": "R"},
    ),
    Row(
        "DELETE",
        "/api/rovers/{rover_id}",
        ex(404, admin=204, teacher=204),
        args={"rover_id": "R_idle"},
    ),
    Row(
        "DELETE",
        "/api/rovers/{rover_id}",
        ex(404, admin=409, teacher=409),  # driven by run X
        args={"rover_id": "R"},
    ),
    # --- missions -------------------------------------------------------------------------
    Row(
        "POST",
        "/api/missions",
        ex(403, admin=201, teacher=201, teacher2=201, owner=201),
        body=teamsim_mission,
    ),
    Row(
        "GET",
        "/api/missions",
        ex(200),
        sees={
            "admin": SCHOOL1_MISSIONS | {"M_2"},
            "teacher": SCHOOL1_MISSIONS,
            "student": {"M", "M_idle"},
            "owner": {"MO"},
            "observer": {"M"},
            "teacher2": {"M_2"},
        },
    ),
    Row(
        "GET",
        "/api/missions/{mission_id}",
        ex(404, admin=200, teacher=200, student=200, observer=200),
        args={"mission_id": "M"},
    ),
    Row(
        "PATCH",
        "/api/missions/{mission_id}",
        ex(404, admin=200, teacher=200, student=403, observer=403),
        args={"mission_id": "M"},
        body={"title": "Renamed mission"},
    ),
    Row(
        "PATCH",
        "/api/missions/{mission_id}",
        ex(404, admin=200, teacher=200, owner=200),
        args={"mission_id": "MO"},
        body={"uplink_delay_s": 60},
    ),
    Row(
        "POST",
        "/api/missions/{mission_id}/duplicate",
        ex(404, admin=201, teacher=201, student=403, observer=403),
        args={"mission_id": "M"},
    ),
    Row(
        "POST",
        "/api/missions/{mission_id}/duplicate",
        ex(404, admin=201, teacher=201, owner=201),
        args={"mission_id": "MO"},
    ),
    Row(
        "DELETE",
        "/api/missions/{mission_id}",
        ex(404, admin=204, teacher=204, student=403),
        args={"mission_id": "M_idle"},
    ),
    Row(
        "DELETE",
        "/api/missions/{mission_id}",
        ex(404, admin=409, teacher=409, student=403, observer=403),  # run X is active
        args={"mission_id": "M"},
    ),
    # --- runs -----------------------------------------------------------------------------
    Row(
        "POST",
        "/api/missions/{mission_id}/runs",
        ex(404, admin=201, teacher=201, student=201),
        args={"mission_id": "M_idle"},
    ),
    Row(
        "POST",
        "/api/missions/{mission_id}/runs",
        ex(404, admin=409, teacher=409, student=409, observer=403),  # R is driven by X
        args={"mission_id": "M"},
    ),
    Row(
        "POST",
        "/api/missions/{mission_id}/runs",
        ex(404, admin=201, teacher=201, student=403, observer=403),
        args={"mission_id": "M"},
        body={"take_over": True},
    ),
    Row(
        "GET",
        "/api/runs",
        ex(200),
        sees={
            "admin": ALL_RUNS,
            "teacher": {"X", "Y"},
            "student": {"X"},
            "owner": set(),
            "observer": {"X"},
            "teacher2": {"Z"},
        },
    ),
    Row(
        "GET",
        "/api/runs/{run_id}",
        ex(404, admin=200, teacher=200, student=200, observer=200),
        args={"run_id": "X"},
    ),
    # a student poking at another class's run
    Row("GET", "/api/runs/{run_id}", ex(404, admin=200, teacher=200), args={"run_id": "Y"}),
    Row(
        "POST",
        "/api/runs/{run_id}/end",
        ex(404, admin=200, teacher=200, student=200, observer=403),
        args={"run_id": "X"},
    ),
    Row("POST", "/api/runs/{run_id}/end", ex(404, admin=200, teacher=200), args={"run_id": "Y"}),
    # --- objectives and results (server/objectives/) ---------------------------------------
    Row("GET", "/api/mission-templates", ex(200)),
    Row(
        "GET",
        "/api/runs/{run_id}/objectives",
        ex(404, admin=200, teacher=200, student=200, observer=200),
        args={"run_id": "X"},
    ),
    Row(
        "GET",
        "/api/runs/{run_id}/objectives",
        ex(404, admin=200, teacher=200),
        args={"run_id": "Y"},
    ),
    Row(
        "GET",
        "/api/classes/{class_id}/results",
        ex(404, admin=200, teacher=200, student=200),
        args={"class_id": "A"},
    ),
    # the classes a mission may have as observers: every school's, for teachers only
    Row(
        "GET",
        "/api/classes/observable",
        ex(403, admin=200, teacher=200, teacher2=200),
        sees={role: {"A", "B", "O", "C2"} for role in ("admin", "teacher", "teacher2")},
    ),
    # another school's class: its teacher and its member (an observer) see it, no one else
    Row(
        "GET",
        "/api/classes/{class_id}/results",
        ex(404, admin=200, teacher2=200, observer=200),
        args={"class_id": "O"},
    ),
    # a run's record, its downloads and a script's preview: whoever sees the run
    *(
        Row(
            method,
            route,
            ex(404, admin=200, teacher=200, student=200, observer=200),
            args={"run_id": "X"},
            body=body,
        )
        for method, route, body in (
            ("GET", "/api/runs/{run_id}/record", None),
            ("GET", "/api/runs/{run_id}/export", None),
            ("GET", "/api/runs/{run_id}/pictures", None),
            ("POST", "/api/runs/{run_id}/script/preview", {"text": "forward 0.5\n"}),
        )
    ),
    Row("GET", "/api/runs/{run_id}/record", ex(404, admin=200, teacher=200), args={"run_id": "Y"}),
    # a picture the run did not take: not found, for those who see the run and the others
    Row(
        "GET",
        "/api/runs/{run_id}/pictures/{name}",
        ex(404),
        args={"run_id": "X", "name": "0123456789abcdef"},
    ),
    # --- the link's run endpoints (rows run once the routes exist; see PENDING) -----------
    Row(
        "POST",
        "/api/runs/{run_id}/script",
        # the driver sends scripts; whether a teacher may too is the link's to decide
        ex(404, admin=(*OK2XX, 403), teacher=(*OK2XX, 403), student=OK2XX, observer=403),
        args={"run_id": "X"},
        body={"text": "forward 0.5\n"},
    ),
    Row(
        "GET",
        "/api/runs/{run_id}/messages",
        ex(404, admin=200, teacher=200, student=200, observer=200),
        args={"run_id": "X"},
    ),
    Row(
        "POST",
        "/api/runs/{run_id}/stop",
        # a teacher's emergency stop; the student's own stop is the link's to decide
        ex(404, admin=OK2XX, teacher=OK2XX, student=(*OK2XX, 403), observer=403),
        args={"run_id": "X"},
    ),
]

# Routes of the contract that another part of the server adds (the link: server/link/).
# Their rows above are skipped while the route is absent from the app.
PENDING = {
    ("POST", "/api/runs/{run_id}/script"),
    ("GET", "/api/runs/{run_id}/messages"),
    ("POST", "/api/runs/{run_id}/stop"),
}
UNSAFE = {"POST", "PATCH", "PUT", "DELETE"}
HTTP_METHODS = UNSAFE | {"GET"}


def _app_routes() -> set[tuple[str, str]]:
    """(method, path) of every /api/ route of the app. Read from the app's OpenAPI document,
    which FastAPI builds by walking `app.routes` (included routers are nested there in
    FastAPI's private types); every /api/ route is in the schema."""
    paths = create_app().openapi()["paths"]
    return {
        (method.upper(), path)
        for path, operations in paths.items()
        if path.startswith("/api/")
        for method in operations
        if method.upper() in HTTP_METHODS
    }


APP_ROUTES = _app_routes()


def test_every_api_route_has_a_row() -> None:
    rows = {(row.method, row.route) for row in ROWS}
    missing = APP_ROUTES - rows
    assert not missing, f"routes without a row in the authorization matrix: {sorted(missing)}"
    assert rows - APP_ROUTES <= PENDING, "rows for routes that are neither in the app nor pending"


def _matches(status: int, expected: Expect) -> bool:
    return status in expected if isinstance(expected, tuple) else status == expected


CASES = [pytest.param(row, role, id=f"{row.label} as {role}") for row in ROWS for role in ROLES]


@pytest.mark.parametrize(("row", "role"), CASES)
async def test_matrix(
    row: Row, role: str, app: FastAPI, client: httpx.AsyncClient, world: World
) -> None:
    if (row.method, row.route) not in APP_ROUTES:
        pytest.skip(f"{row.method} {row.route} is not in the app yet (pending, the link's)")
    body = row.body(world, role) if callable(row.body) else row.body
    before = await fingerprint(app)
    reply = await client.request(
        row.method,
        row.path(world),
        headers=world.headers(role),
        **({"data": body} if row.form else {"json": body}),
    )
    expected = row.expect[role]
    assert _matches(reply.status_code, expected), (
        f"{row.label} as {role}: {reply.status_code} (expected {expected}): {reply.text}"
    )
    if reply.status_code >= 400:
        assert "detail" in reply.json(), reply.text
    if row.method not in UNSAFE or reply.status_code >= 400:
        assert await fingerprint(app) == before, f"{row.label} as {role} changed the database"
    if row.sees is not None and reply.status_code == 200:
        items = reply.json()["items"]
        seen = {item[row.id_key] for item in items}
        assert seen == {world.ids[name] for name in row.sees[role]}, (
            f"{row.label} as {role} sees {sorted(seen)}"
        )
        assert reply.json()["total"] == len(seen)
