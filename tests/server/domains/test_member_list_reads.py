"""A class's member list: each member's JSON is kept in the database's read cache, who may
see the class and which members are on the page are read on every request, and every change
shows in the very next read, whoever made it."""

from __future__ import annotations

import httpx
import pytest
from fastapi import FastAPI
from sqlalchemy import delete, update

from server.accounts.models import User
from server.classes.models import ClassMember
from server.core.change_counters import MEMBERS
from server.core.database import Database
from server.runtime import runtime_of
from tests.server.conftest import statements_run, write_elsewhere
from tests.server.domains.conftest import World


def _reads_member_rows(seen: list[str]) -> bool:
    return any("users.username" in sql for sql in seen)


async def members(
    client: httpx.AsyncClient, world: World, role: str, class_: str
) -> httpx.Response:
    return await client.get(
        f"/api/classes/{world.ids[class_]}/members", headers=world.headers(role)
    )


async def test_a_kept_page_is_the_page_read_afresh_and_its_class_is_checked_each_time(
    app: FastAPI, client: httpx.AsyncClient, world: World
) -> None:
    cache = runtime_of(app).db.cache
    for role, class_ in (("teacher", "A"), ("student", "A"), ("admin", "B"), ("teacher2", "O")):
        for query in ("", "?limit=1", "?offset=1", "?offset=9"):
            path = f"/api/classes/{world.ids[class_]}/members{query}"
            cache.clear()
            with statements_run(app) as fresh_seen:
                fresh = await client.get(path, headers=world.headers(role))
            with statements_run(app) as kept_seen:
                kept = await client.get(path, headers=world.headers(role))
            assert fresh.status_code == kept.status_code == 200, (role, path, fresh.text)
            assert kept.content == fresh.content, (role, path)
            if fresh.json()["items"]:
                assert _reads_member_rows(fresh_seen), (role, path, fresh_seen)
            assert not _reads_member_rows(kept_seen), (role, path, kept_seen)
    listed = (await members(client, world, "teacher", "A")).json()["items"]
    assert cache.size_of(MEMBERS) == len(listed) > 0
    # what is kept of class A never answers one who may not see it
    for role in ("student2", "teacher2", "observer"):
        assert (await members(client, world, role, "A")).status_code == 404, role


async def test_a_member_renamed_or_removed_elsewhere_shows_in_the_next_read(
    app: FastAPI, client: httpx.AsyncClient, world: World
) -> None:
    before = (await members(client, world, "teacher", "A")).json()["items"]
    assert [m["display_name"] for m in before if m["user_id"] == world.ids["student"]] != ["Ada"]
    write_elsewhere(app, "UPDATE users SET display_name = 'Ada' WHERE id = ?", world.ids["student"])
    renamed = (await members(client, world, "teacher", "A")).json()["items"]
    assert [m["display_name"] for m in renamed if m["user_id"] == world.ids["student"]] == ["Ada"]
    write_elsewhere(app, "DELETE FROM class_members WHERE user_id = ?", world.ids["student"])
    left = (await members(client, world, "teacher", "A")).json()
    assert world.ids["student"] not in [m["user_id"] for m in left["items"]]
    assert left["total"] == len(before) - 1


@pytest.mark.backends  # (the triggers of both dialects)
async def test_writes_by_another_database_show_in_the_next_read(
    app: FastAPI, client: httpx.AsyncClient, world: World
) -> None:
    student = world.ids["student"]
    assert (await members(client, world, "teacher", "A")).status_code == 200  # kept
    other = Database(runtime_of(app).settings.resolved_database_url)
    try:
        async with other.transaction() as session:
            await session.execute(update(User).where(User.id == student).values(display_name="Bo"))
        shown = (await members(client, world, "teacher", "A")).json()["items"]
        assert [m["display_name"] for m in shown if m["user_id"] == student] == ["Bo"]
        async with other.transaction() as session:
            await session.execute(delete(ClassMember).where(ClassMember.user_id == student))
        shown = (await members(client, world, "teacher", "A")).json()["items"]
        assert student not in [m["user_id"] for m in shown]
    finally:
        await other.dispose()
