"""A list shows each item as its own read does: the list reads rows (not ORM objects) and
answers a whole page at once, so here every list item is compared with the single read of
the same item, field for field, for each role that lists it."""

from __future__ import annotations

from typing import Any

import httpx
import pytest

from tests.server.domains.conftest import World

# (the list, the read of one of its items, with "{id}" for the item's id)
LISTS = [
    ("/api/users", "/api/users/{id}"),
    ("/api/classes", "/api/classes/{id}"),
    ("/api/rovers", "/api/rovers/{id}"),
    ("/api/yards", "/api/yards/{id}"),
    ("/api/runs", "/api/runs/{id}"),
]
LISTING_ROLES = ("admin", "teacher", "student", "owner", "observer")


async def _get(client: httpx.AsyncClient, world: World, role: str, path: str) -> Any:
    reply = await client.get(path, headers=world.headers(role))
    assert reply.status_code == 200, (path, role, reply.text)
    return reply.json()


@pytest.mark.parametrize(("list_path", "item_path"), LISTS)
async def test_each_listed_item_is_the_item_as_read_alone(
    client: httpx.AsyncClient, world: World, list_path: str, item_path: str
) -> None:
    compared = 0
    for role in LISTING_ROLES:
        page = await _get(client, world, role, list_path)
        assert page["offset"] == 0 and page["limit"] == 50
        assert page["total"] == len(page["items"])  # (no list here fills a page)
        for item in page["items"]:
            alone = await _get(client, world, role, item_path.format(id=item["id"]))
            # the single read may carry more (a run names its yard); what the list shows agrees
            assert item == {key: alone.get(key) for key in item}
            compared += 1
    assert compared > 0, f"{list_path} listed nothing for any role"


async def test_users_and_rovers_lists_never_show_secrets(
    client: httpx.AsyncClient, world: World
) -> None:
    users = await _get(client, world, "admin", "/api/users")
    assert users["items"] and all("password_hash" not in user for user in users["items"])
    rovers = await _get(client, world, "admin", "/api/rovers")
    assert rovers["items"] and all("token_hash" not in rover for rover in rovers["items"])


async def test_class_members_list_names_each_member(
    client: httpx.AsyncClient, world: World
) -> None:
    class_id = world.ids["A"]
    members = await _get(client, world, "teacher", f"/api/classes/{class_id}/members")
    assert members["total"] == len(members["items"]) > 0
    for member in members["items"]:
        assert set(member) == {"user_id", "username", "display_name", "role", "added_at"}
        user = await _get(client, world, "teacher", f"/api/users/{member['user_id']}")
        assert (member["username"], member["display_name"], member["role"]) == (
            user["username"],
            user["display_name"],
            user["role"],
        )


async def test_a_page_past_the_first_counts_the_whole_list(
    client: httpx.AsyncClient, world: World
) -> None:
    everyone = await _get(client, world, "admin", "/api/users")
    page = await _get(client, world, "admin", "/api/users?offset=1&limit=1")
    assert page["total"] == everyone["total"] and page["offset"] == 1 and page["limit"] == 1
    assert page["items"] == everyone["items"][1:2]
    past = await _get(client, world, "admin", f"/api/users?offset={everyone['total']}")
    assert past["items"] == [] and past["total"] == everyone["total"]
