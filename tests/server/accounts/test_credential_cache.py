"""The credential cache: reads trust a recent lookup, but never past a logout, a role or
password change, a deactivation or a deletion made through this server, and for changes made
elsewhere no longer than its lifetime and one refresh; changes always look the caller up
afresh."""

from __future__ import annotations

import asyncio
import datetime as dt
from collections.abc import AsyncIterator
from typing import Any

import httpx
import pytest
from fastapi import FastAPI
from sqlalchemy import inspect

from server.accounts.credential_cache import CredentialCache
from server.accounts.models import ApiToken
from server.accounts.service import lookup_api_token
from server.app import create_app
from server.core.revocations import Revocations
from server.core.settings import Settings
from server.deps import CSRF_HEADER, SESSION_COOKIE
from tests.server.conftest import (
    CacheClock,
    MakeActor,
    client_for,
    revoke_tokens_elsewhere,
    second_app,
    selects_run,
)
from tests.waiting import eventually


async def me_twice(client: httpx.AsyncClient, app: FastAPI, headers: dict[str, str]) -> None:
    """Two reads, the second from the cache (so the tests below start from a cached entry)."""
    assert (await client.get("/api/me", headers=headers)).status_code == 200
    assert (await client.get("/api/me", headers=headers)).status_code == 200
    assert len(app.state.credential_cache) >= 1


async def test_logout_is_final_at_once_for_a_cached_token(
    app: FastAPI, client: httpx.AsyncClient, make_actor: MakeActor
) -> None:
    teacher = await make_actor("teacher")
    await me_twice(client, app, teacher.headers)
    assert (await client.post("/api/auth/logout", headers=teacher.headers)).status_code == 204
    assert (await client.get("/api/me", headers=teacher.headers)).status_code == 401


async def test_logout_is_final_at_once_for_a_cached_cookie(
    app: FastAPI, client: httpx.AsyncClient, make_actor: MakeActor
) -> None:
    student = await make_actor("student")
    login = await client.post(
        "/api/auth/login", json={"username": student.user.username, "password": student.password}
    )
    csrf, cookie = login.json()["csrf_token"], client.cookies.get(SESSION_COOKIE)
    assert cookie
    await me_twice(client, app, {})
    assert (await client.post("/api/auth/logout", headers={CSRF_HEADER: csrf})).status_code == 204
    client.cookies.set(SESSION_COOKIE, cookie)
    assert (await client.get("/api/me")).status_code == 401


@pytest.mark.parametrize(
    "change",
    [{"role": "observer"}, {"is_active": False}, {"password": "an-entirely-new-one"}],
    ids=["role", "deactivation", "password"],
)
async def test_a_change_to_the_user_revokes_cached_credentials_at_once(
    app: FastAPI, client: httpx.AsyncClient, make_actor: MakeActor, change: dict[str, Any]
) -> None:
    admin = await make_actor("admin")
    student = await make_actor("student")
    await me_twice(client, app, student.headers)
    changed = await client.patch(f"/api/users/{student.id}", json=change, headers=admin.headers)
    assert changed.status_code == 200, changed.text
    assert (await client.get("/api/me", headers=student.headers)).status_code == 401


async def test_a_deleted_user_is_refused_at_once(
    app: FastAPI, client: httpx.AsyncClient, make_actor: MakeActor
) -> None:
    teacher = await make_actor("teacher")
    student = await make_actor("student")
    await me_twice(client, app, student.headers)
    gone = await client.delete(f"/api/users/{student.id}", headers=teacher.headers)
    assert gone.status_code == 204
    assert (await client.get("/api/me", headers=student.headers)).status_code == 401


async def test_a_changed_display_name_shows_in_the_next_read(
    app: FastAPI, client: httpx.AsyncClient, make_actor: MakeActor
) -> None:
    student = await make_actor("student")
    await me_twice(client, app, student.headers)
    renamed = await client.patch(
        f"/api/users/{student.id}", json={"display_name": "Ada"}, headers=student.headers
    )
    assert renamed.status_code == 200
    assert (await client.get("/api/me", headers=student.headers)).json()["display_name"] == "Ada"


@pytest.fixture
async def short_lived_cache(app: FastAPI) -> AsyncIterator[FastAPI]:
    async with second_app(app, credential_cache_s=0.3) as other:
        yield other


async def test_a_revocation_made_elsewhere_shows_within_the_cache_lifetime(
    short_lived_cache: FastAPI, make_actor: MakeActor, cache_clock: CacheClock
) -> None:
    teacher = await make_actor("teacher")
    async with client_for(short_lived_cache) as client:
        await me_twice(client, short_lived_cache, teacher.headers)
        revoke_tokens_elsewhere(short_lived_cache, teacher.id)
        # a change never trusts the cache: refused at once
        refused = await client.post(
            "/api/classes", json={"name": "Not now"}, headers=teacher.headers
        )
        assert refused.status_code == 401
        # past its lifetime the entry is answered with once more, and read again behind
        cache_clock.advance(0.35)
        assert (await client.get("/api/me", headers=teacher.headers)).status_code == 200

        async def refused() -> bool:
            return (await client.get("/api/me", headers=teacher.headers)).status_code == 401

        await eventually(refused, what="the lookup behind the request refuses the token")


async def test_concurrent_misses_share_one_lookup(
    app: FastAPI, client: httpx.AsyncClient, make_actor: MakeActor
) -> None:
    teacher = await make_actor("teacher")
    with selects_run(app, "api_tokens") as lookups:
        replies = await asyncio.gather(
            *(client.get("/api/me", headers=teacher.headers) for _ in range(20))
        )
    assert {reply.status_code for reply in replies} == {200}
    assert len(lookups) == 1, lookups


async def test_a_garbage_token_is_never_cached(app: FastAPI, client: httpx.AsyncClient) -> None:
    for _ in range(3):
        reply = await client.get("/api/me", headers={"Authorization": "Bearer nothing-at-all"})
        assert reply.status_code == 401
    assert len(app.state.credential_cache) == 0


async def test_each_hit_is_its_own_detached_object_a_session_can_take(
    app: FastAPI, make_actor: MakeActor
) -> None:
    teacher = await make_actor("teacher")
    cache = CredentialCache(Revocations(), ttl_s=60)
    db = app.state.db
    first = await lookup_api_token(db, cache, teacher.token)  # a miss: read and stored
    hits = [await lookup_api_token(db, cache, teacher.token) for _ in range(2)]
    assert hits[0][0] is not hits[1][0] and hits[0][1] is not hits[1][1]
    for user, token in hits:
        assert inspect(user).detached and inspect(user).identity == (teacher.id,)
        assert user.username == first[0].username and user.role is first[0].role
        assert inspect(token).detached and token.id == first[1].id
    # a session takes a hit as the persistent row it is: a change to it is written
    user, token = hits[0]
    async with db.transaction() as session:
        session.add(token)
        token.revoked_at = dt.datetime.now(dt.UTC)
    async with db.transaction() as session:
        stored = await session.get(ApiToken, token.id)
        assert stored is not None and stored.revoked_at is not None


async def test_each_start_of_the_app_begins_with_empty_caches(
    settings: Settings, make_actor: MakeActor
) -> None:
    """The caches belong to the lifespan's database: an app object started again (as the
    shared test app is, on a fresh database) trusts nothing it cached before."""
    teacher = await make_actor("teacher")
    app = create_app(settings)
    for _ in range(2):
        async with app.router.lifespan_context(app):
            assert len(app.state.credential_cache) == 0 and len(app.state.read_cache) == 0
            async with client_for(app) as client:
                await me_twice(client, app, teacher.headers)
