"""The same server on PostgreSQL, chosen by URL alone: migrations and the accounts rules."""

from __future__ import annotations

from collections.abc import AsyncIterator
from pathlib import Path

import pytest
from alembic import command
from fastapi import FastAPI

from server.app import create_app
from server.core.migrate import alembic_config, downgrade_to_base, upgrade_to_head
from server.runtime import runtime_of
from tests.server.conftest import client_for, make_settings


@pytest.fixture(scope="module")
def migrated_postgres(postgres_url: str) -> str:
    upgrade_to_head(postgres_url)
    return postgres_url


def test_migrations_round_trip_and_no_drift(postgres_url: str) -> None:
    upgrade_to_head(postgres_url)
    command.check(alembic_config(postgres_url))
    downgrade_to_base(postgres_url)
    upgrade_to_head(postgres_url)
    command.check(alembic_config(postgres_url))


@pytest.fixture
async def pg_app(migrated_postgres: str, tmp_path: Path) -> AsyncIterator[FastAPI]:
    app = create_app(make_settings(tmp_path, database_url=migrated_postgres))
    async with app.router.lifespan_context(app):
        yield app


async def create_first_user(app: FastAPI, username: str, password: str, role: str) -> None:
    """A user made straight in the database, as `marsyard user create` does."""
    from server.accounts.models import Role
    from server.accounts.schemas import UserCreate
    from server.accounts.service import create_user

    async with runtime_of(app).db.transaction() as session:
        data = UserCreate(username=username, password=password, role=Role(role))
        await create_user(session, runtime_of(app).hasher, None, data)


async def test_accounts_work_on_postgres(pg_app: FastAPI, tmp_path: Path) -> None:
    name = f"pgadmin{tmp_path.name[-6:]}".replace("-", "")
    await create_first_user(pg_app, name, "pg-admin-pw", "admin")
    async with client_for(pg_app) as http:
        token = await http.post(
            "/api/auth/token", data={"username": name, "password": "pg-admin-pw"}
        )
        assert token.status_code == 200
        headers = {"Authorization": f"Bearer {token.json()['access_token']}"}
        body = {"username": f"{name}s", "password": "long-enough", "role": "student"}
        assert (await http.post("/api/users", json=body, headers=headers)).status_code == 201
        dup = await http.post("/api/users", json=body, headers=headers)
        assert dup.status_code == 409
        too_big = await http.get(f"/api/users/{2**40}", headers=headers)
        assert too_big.status_code == 422
        me = await http.get("/api/me", headers=headers)
        assert me.json()["created_at"].endswith("Z") or "+00:00" in me.json()["created_at"]


async def test_the_mission_list_pages_on_postgres(pg_app: FastAPI, tmp_path: Path) -> None:
    """Its statements are built once with bind parameters for who asks and which page."""
    name = f"pgteacher{tmp_path.name[-6:]}".replace("-", "")
    await create_first_user(pg_app, name, "pg-teacher-pw", "teacher")
    async with client_for(pg_app) as http:

        async def token_for(username: str, password: str) -> dict[str, str]:
            form = {"username": username, "password": password}
            reply = await http.post("/api/auth/token", data=form)
            assert reply.status_code == 200, reply.text
            return {"Authorization": f"Bearer {reply.json()['access_token']}"}

        async def created(path: str, body: dict[str, object], headers: dict[str, str]) -> int:
            reply = await http.post(path, json=body, headers=headers)
            assert reply.status_code == 201, reply.text
            return int(reply.json()["id"])

        teacher = await token_for(name, "pg-teacher-pw")
        student_body = {"username": f"{name}s", "password": "long-enough", "role": "student"}
        student_id = await created("/api/users", student_body, teacher)
        class_id = await created("/api/classes", {"name": f"{name} class"}, teacher)
        member = {"user_id": student_id}
        assert (
            await http.post(f"/api/classes/{class_id}/members", json=member, headers=teacher)
        ).is_success
        yard_id = (await http.get("/api/yards", headers=teacher)).json()["items"][0]["id"]
        rover = {"name": f"{name}-rover", "yard_id": yard_id}
        rover_id = await created("/api/rovers", rover, teacher)
        missions = [
            await created(
                "/api/missions",
                {
                    "title": f"Mission {i}",
                    "yard_id": yard_id,
                    "rover_id": rover_id,
                    "kind": "script",
                    "uplink_delay_s": 1.0,
                    "downlink_delay_s": 1.0,
                    "class_ids": [class_id] if i < 3 else [],
                },
                teacher,
            )
            for i in range(4)
        ]
        student = await token_for(f"{name}s", "long-enough")

        async def page(headers: dict[str, str], query: str) -> tuple[list[int], int]:
            reply = await http.get(f"/api/missions{query}", headers=headers)
            assert reply.status_code == 200, reply.text
            return [item["id"] for item in reply.json()["items"]], reply.json()["total"]

        assert await page(student, "?limit=2") == (missions[:2], 3)
        assert await page(student, "?offset=2&limit=2") == (missions[2:3], 3)
        assert await page(student, "?offset=5") == ([], 3)
        listed, total = await page(teacher, "?limit=500")
        assert set(missions) <= set(listed) and total >= 4


async def test_a_unit_of_work_reads_and_writes_on_one_connection_on_postgres(
    migrated_postgres: str, tmp_path: Path
) -> None:
    """A read below the ORM, then the ORM's write: one connection, one transaction, committed
    whole or rolled back whole (`UnitSession`, on a driver that waits)."""
    import sqlalchemy as sa

    from server.accounts.models import School
    from server.core.database import Database
    from server.core.unit_of_work import read_rows

    prefix = f"pg-unit-{tmp_path.name[-6:]}"
    named = sa.select(School.name).where(School.name.startswith(prefix)).order_by(School.name)
    db = Database(migrated_postgres)
    pool = db.engine.sync_engine.pool

    async def names() -> list[str]:
        async with db.transaction() as session:
            return [row.name for row in await read_rows(session, named)]

    try:
        async with db.transaction() as session:
            assert await read_rows(session, named) == []
            assert session.sync_session.get_transaction() is None
            session.add(School(name=f"{prefix}-a"))
            await session.flush()
            assert [row.name for row in await read_rows(session, named)] == [f"{prefix}-a"]
            assert pool.checkedout() == 1  # type: ignore[attr-defined]
        with pytest.raises(RuntimeError):
            async with db.transaction() as session:
                await read_rows(session, named)
                session.add(School(name=f"{prefix}-b"))
                await session.flush()
                raise RuntimeError("rolled back")
        assert await names() == [f"{prefix}-a"]
        assert pool.checkedout() == 0  # type: ignore[attr-defined]
    finally:
        async with db.transaction() as session:
            await session.execute(sa.delete(School).where(School.name.startswith(prefix)))
        await db.dispose()


async def test_a_database_whose_school_sequence_lagged_creates_schools_after_upgrade(
    postgres_url: str,
) -> None:
    """Before 0001 let the sequence number school 1, a PostgreSQL database had its sequence
    behind the rows; 0004 moves it on, so the next school gets a fresh id."""
    import sqlalchemy as sa
    from sqlalchemy.ext.asyncio import create_async_engine

    upgrade_to_head(postgres_url)
    command.downgrade(alembic_config(postgres_url), "i15curriculum")
    engine = create_async_engine(postgres_url)
    try:
        async with engine.begin() as connection:
            await connection.execute(sa.text("DELETE FROM schools WHERE id > 1"))
            # as an old database has it: school 1 there, the sequence never used
            await connection.execute(
                sa.text("SELECT setval(pg_get_serial_sequence('schools', 'id'), 1, false)")
            )
        upgrade_to_head(postgres_url)
        async with engine.begin() as connection:
            await connection.execute(
                sa.text("INSERT INTO schools (name, created_at) VALUES ('Second', now())")
            )
            ids = (await connection.execute(sa.text("SELECT id FROM schools ORDER BY id"))).all()
        assert [row.id for row in ids][:2] == [1, 2]
    finally:
        async with engine.begin() as connection:
            await connection.execute(sa.text("DELETE FROM schools WHERE name = 'Second'"))
        await engine.dispose()


async def test_a_yard_document_stored_before_orjson_is_rewritten_compact(
    postgres_url: str,
) -> None:
    """The yards list answers a map with its document's stored text: migration 0005 rewrites
    one that Python's `json` stored (with spaces) as orjson writes it, in PostgreSQL's json."""
    import sqlalchemy as sa
    from sqlalchemy.ext.asyncio import create_async_engine

    upgrade_to_head(postgres_url)
    command.downgrade(alembic_config(postgres_url), "0004")
    engine = create_async_engine(postgres_url)
    try:
        async with engine.begin() as connection:
            await connection.execute(
                sa.text(
                    "INSERT INTO yards (name, kind, title, document, created_at)"
                    " VALUES ('pg-old', 'virtual', 'Old', CAST(:document AS JSON), now())"
                ),
                {"document": '{"name": "pg-old", "size": [6.0, 8.5], "landmarks": []}'},
            )
        upgrade_to_head(postgres_url)
        async with engine.begin() as connection:
            stored = await connection.scalar(
                sa.text("SELECT CAST(document AS TEXT) FROM yards WHERE name = 'pg-old'")
            )
        assert stored == '{"name":"pg-old","size":[6.0,8.5],"landmarks":[]}'
    finally:
        async with engine.begin() as connection:
            await connection.execute(sa.text("DELETE FROM yards WHERE name = 'pg-old'"))
        await engine.dispose()
