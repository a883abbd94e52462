"""`GET /api/missions` answered from the caches before routing (`server.core.fast_reads`):
byte for byte what the route answers, only when the caches can answer, and refused at once
when the caller's credential is revoked."""

from __future__ import annotations

from collections.abc import AsyncIterator

import httpx
import pytest
from fastapi import FastAPI

from server.core.pagination import plain_page
from server.deps import CSRF_HEADER, SESSION_COOKIE
from tests.server.conftest import CacheClock, client_for, revoke_tokens_elsewhere, second_app
from tests.server.domains.conftest import World
from tests.waiting import eventually

PATH = "/api/missions"


def fast_reads(app: FastAPI) -> float:
    """How many requests the shortcut has answered."""
    return app.state.metrics.fast_reads.labels(PATH)._value.get()


async def get_twice(
    app: FastAPI, client: httpx.AsyncClient, url: str, headers: dict[str, str]
) -> tuple[httpx.Response, httpx.Response]:
    """The route's answer (a miss, which fills the caches) and then the shortcut's."""
    before = fast_reads(app)
    routed = await client.get(url, headers=headers)
    assert fast_reads(app) == before
    fast = await client.get(url, headers=headers)
    assert fast_reads(app) == before + 1, "the second read was not answered from the caches"
    return routed, fast


@pytest.mark.parametrize("role", ["admin", "teacher", "student", "observer", "owner"])
@pytest.mark.parametrize("query", ["", "?limit=1", "?offset=1&limit=2", "?offset=500"])
async def test_the_shortcut_answers_what_the_route_answers(
    app: FastAPI, client: httpx.AsyncClient, world: World, role: str, query: str
) -> None:
    routed, fast = await get_twice(app, client, PATH + query, world.headers(role))
    assert routed.status_code == fast.status_code == 200
    assert fast.content == routed.content
    assert fast.headers.multi_items() == routed.headers.multi_items()


async def test_a_browser_session_is_answered_from_the_caches_too(
    app: FastAPI, client: httpx.AsyncClient, world: World
) -> None:
    student = world.actors["student"]
    login = await client.post(
        "/api/auth/login", json={"username": student.user.username, "password": student.password}
    )
    assert login.status_code == 200, login.text
    routed, fast = await get_twice(app, client, PATH, {})
    assert fast.content == routed.content
    assert {item["id"] for item in fast.json()["items"]} == {world.ids["M"], world.ids["M_idle"]}

    csrf = login.json()["csrf_token"]
    cookie = client.cookies.get(SESSION_COOKIE)
    assert (await client.post("/api/auth/logout", headers={CSRF_HEADER: csrf})).status_code == 204
    client.cookies.set(SESSION_COOKIE, str(cookie))
    assert (await client.get(PATH)).status_code == 401


@pytest.mark.parametrize(
    ("query", "status", "named"),
    [
        ("?limit=0", 422, "limit"),
        ("?limit=501", 422, "limit"),
        ("?limit=ten", 422, "limit"),
        ("?offset=-1", 422, "offset"),
        ("?offset=1000001", 422, "offset"),
        ("?limit=", 422, "limit"),
        ("?limit=2&limit=3", 200, None),
        ("?limit=2&sort=title", 200, None),
        ("?limit=%32", 200, None),
    ],
)
async def test_any_other_query_goes_to_the_route(
    app: FastAPI,
    client: httpx.AsyncClient,
    world: World,
    query: str,
    status: int,
    named: str | None,
) -> None:
    teacher = world.headers("teacher")
    await get_twice(app, client, PATH, teacher)  # the caller and a page are cached
    before = fast_reads(app)
    reply = await client.get(PATH + query, headers=teacher)
    assert reply.status_code == status, reply.text
    if named is not None:
        assert reply.json()["detail"][0]["loc"] == ["query", named]
    assert fast_reads(app) == before


@pytest.mark.parametrize(
    "headers",
    [
        {},
        {"Authorization": "Bearer not-a-token"},
        {"Authorization": "Basic dGVhY2hlcjpwdw=="},
        {"Cookie": f"{SESSION_COOKIE}=not-a-session"},
    ],
)
async def test_a_caller_the_caches_do_not_know_gets_the_routes_401(
    app: FastAPI, client: httpx.AsyncClient, world: World, headers: dict[str, str]
) -> None:
    await get_twice(app, client, PATH, world.headers("teacher"))
    before = fast_reads(app)
    reply = await client.get(PATH, headers=headers)
    assert reply.status_code == 401, reply.text
    assert reply.json()["detail"]
    assert fast_reads(app) == before


async def test_a_revoked_token_is_refused_at_once(
    app: FastAPI, client: httpx.AsyncClient, world: World
) -> None:
    student = world.headers("student")
    await get_twice(app, client, PATH, student)
    assert (await client.post("/api/auth/logout", headers=student)).status_code == 204
    assert (await client.get(PATH, headers=student)).status_code == 401


@pytest.mark.parametrize(
    "change", [{"role": "observer"}, {"is_active": False}], ids=["role", "deactivation"]
)
async def test_a_change_to_the_student_refuses_their_next_read_at_once(
    app: FastAPI, client: httpx.AsyncClient, world: World, change: dict[str, object]
) -> None:
    student = world.headers("student")
    await get_twice(app, client, PATH, student)
    changed = await client.patch(
        f"/api/users/{world.ids['student']}", json=change, headers=world.headers("admin")
    )
    assert changed.status_code == 200, changed.text
    assert (await client.get(PATH, headers=student)).status_code == 401


@pytest.fixture
async def short_lived_credentials(app: FastAPI) -> AsyncIterator[FastAPI]:
    """A second app on the same database, whose credential cache trusts a lookup 0.3 s."""
    async with second_app(app, credential_cache_s=0.3) as other:
        yield other


async def test_a_token_revoked_elsewhere_is_refused_within_the_cache_lifetime(
    short_lived_credentials: FastAPI, world: World, cache_clock: CacheClock
) -> None:
    app = short_lived_credentials
    async with client_for(app) as client:
        student = world.headers("student")
        await get_twice(app, client, PATH, student)
        revoke_tokens_elsewhere(app, world.ids["student"])
        assert (await client.get(PATH, headers=student)).status_code == 200  # not seen yet
        # past its lifetime the entry is answered with once more, and looked up again behind
        cache_clock.advance(0.35)
        before = fast_reads(app)
        assert (await client.get(PATH, headers=student)).status_code == 200
        assert fast_reads(app) == before + 1

        # refused once that lookup is done (while the clock stands still, before twice the
        # lifetime: the lookup behind the request did it, not the expiry)
        async def refused() -> bool:
            return (await client.get(PATH, headers=student)).status_code == 401

        await eventually(refused, what="the lookup behind the request refuses the token")


async def test_only_a_get_is_answered(
    app: FastAPI, client: httpx.AsyncClient, world: World
) -> None:
    teacher = world.headers("teacher")
    await get_twice(app, client, PATH, teacher)
    before = fast_reads(app)
    await client.head(PATH, headers=teacher)  # whatever the routes answer (GET only, now)
    assert (await client.post(PATH, json={}, headers=teacher)).status_code == 422
    assert fast_reads(app) == before


async def test_metrics_count_the_shortcuts_answers_under_the_route(
    app: FastAPI, client: httpx.AsyncClient, world: World
) -> None:
    def served() -> float:
        return app.state.metrics.requests.labels("GET", PATH, "200")._value.get()

    before = served()
    await get_twice(app, client, PATH, world.headers("teacher"))
    assert served() == before + 2
    text = (await client.get("/metrics")).text
    assert f'marsyard_fast_reads_total{{path="{PATH}"}}' in text


@pytest.mark.parametrize(
    ("query", "page"),
    [
        (b"", (0, 50)),
        (b"limit=1", (0, 1)),
        (b"offset=20&limit=10", (20, 10)),
        (b"limit=500&offset=1000000", (1_000_000, 500)),
        (b"limit=007", (0, 7)),
        (b"limit=0", None),
        (b"limit=501", None),
        (b"offset=1000001", None),
        (b"limit=-1", None),
        (b"limit=+1", None),
        (b"limit=1.0", None),
        (b"limit=\xd9\xa3", None),  # an Arabic-Indic digit: for the route to judge
        (b"limit", None),
        (b"limit=1&limit=1", None),
        (b"other=1", None),
        (b"limit=1&", None),
    ],
)
def test_a_plain_page_is_read_from_the_query_string(
    query: bytes, page: tuple[int, int] | None
) -> None:
    assert plain_page(query) == page
