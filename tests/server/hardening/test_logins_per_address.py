"""Nobody can lock an account by guessing wrong: throttling is per account and address."""

from __future__ import annotations

from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

import httpx
from fastapi import FastAPI

from tests.server.conftest import MakeActor


@asynccontextmanager
async def client_from(app: FastAPI, address: str) -> AsyncIterator[httpx.AsyncClient]:
    transport = httpx.ASGITransport(app=app, client=(address, 40000))
    async with httpx.AsyncClient(transport=transport, base_url="http://testserver") as http:
        yield http


async def _token(client: httpx.AsyncClient, username: str, password: str) -> int:
    reply = await client.post("/api/auth/token", data={"username": username, "password": password})
    return reply.status_code


async def test_guessing_from_one_address_does_not_lock_the_owner_out(
    app: FastAPI, make_actor: MakeActor
) -> None:
    student = await make_actor("student")
    name = student.user.username
    async with client_from(app, "203.0.113.9") as attacker:
        for _ in range(10):
            assert await _token(attacker, name, "a-wrong-guess") in (401, 429)
        # the guessing address is backed off, even with the right password
        assert await _token(attacker, name, student.password) == 429
    async with client_from(app, "198.51.100.7") as school:
        assert await _token(school, name, student.password) == 200


async def test_an_account_guessed_from_many_addresses_backs_off_each_failing_one(
    app: FastAPI, make_actor: MakeActor
) -> None:
    student = await make_actor("student")
    name = student.user.username
    for n in range(8):  # a botnet: one wrong guess from each address
        async with client_from(app, f"203.0.113.{n}") as bot:
            assert await _token(bot, name, "a-wrong-guess") == 401
    async with client_from(app, "203.0.113.1") as bot:
        # one failure from here, but the account is under attack: this address waits
        assert await _token(bot, name, "another-guess") == 429
    async with client_from(app, "198.51.100.7") as school:
        assert await _token(school, name, student.password) == 200
    async with client_from(app, "203.0.113.2") as bot:  # the owner's login cleared only theirs
        assert await _token(bot, name, "a-third-guess") == 429
