"""Mission settings whose consequence the server could not keep are refused with 422."""

from __future__ import annotations

from typing import Any

import httpx
import pytest
from fastapi import FastAPI

from tests.server.domains.conftest import World, fingerprint
from tests.server.domains.test_missions import body_for


def deep(levels: int) -> dict[str, Any]:
    value: dict[str, Any] = {}
    for _ in range(levels):
        value = {"a": value}
    return value


BAD: list[tuple[str, str]] = [
    ('"uplink_bandwidth_bps": 1e-9', "uplink_bandwidth_bps"),
    ('"downlink_bandwidth_bps": 50', "downlink_bandwidth_bps"),
    ('"params": {"note": "\\ud800"}', "params"),
    ('"params": ' + str(deep(300)).replace("'", '"'), "params"),
    ('"params": ' + str(deep(40)).replace("'", '"'), "params"),
]


@pytest.mark.parametrize(("fragment", "field"), BAD)
async def test_unkeepable_settings_are_422_naming_the_field(
    app: FastAPI, client: httpx.AsyncClient, world: World, fragment: str, field: str
) -> None:
    before = await fingerprint(app)
    body = httpx.Request("POST", "/", json=body_for(world)).content.decode()
    text = body[:-1] + ", " + fragment + "}"  # raw JSON: a lone surrogate cannot be dumped
    headers = world.headers("teacher") | {"Content-Type": "application/json"}
    reply = await client.post("/api/missions", content=text.encode(), headers=headers)
    assert reply.status_code == 422, reply.text
    assert any(field in err["loc"] for err in reply.json()["detail"]), reply.text
    assert await fingerprint(app) == before
