"""Duplicating a mission: everything but its id, runs and title is the same."""

from __future__ import annotations

import httpx

from tests.server.domains.conftest import World

SAME = {
    "kind",
    "yard_id",
    "rover_id",
    "uplink_delay_s",
    "downlink_delay_s",
    "windows",
    "class_ids",
    "observer_class_ids",
    "uplink_bandwidth_bps",
    "downlink_bandwidth_bps",
    "message_ttl_s",
    "params",
    "description",
    "school_id",
}


async def test_a_copy_has_the_same_settings_a_new_title_and_no_runs(
    client: httpx.AsyncClient, world: World
) -> None:
    teacher = world.actors["teacher"].headers
    original = (await client.get(f"/api/missions/{world.ids['M']}", headers=teacher)).json()
    answer = await client.post(f"/api/missions/{world.ids['M']}/duplicate", headers=teacher)
    assert answer.status_code == 201, answer.text
    copy = answer.json()
    assert copy["id"] != original["id"]
    assert copy["title"] == f"{original['title']} (copy)"
    assert {k: copy[k] for k in SAME} == {k: original[k] for k in SAME}
    runs = (await client.get("/api/runs?limit=500", headers=teacher)).json()["items"]
    assert [r for r in runs if r["mission_id"] == copy["id"]] == []
    # the copy is independent: changing it leaves the original alone
    await client.patch(f"/api/missions/{copy['id']}", json={"uplink_delay_s": 180}, headers=teacher)
    again = (await client.get(f"/api/missions/{world.ids['M']}", headers=teacher)).json()
    assert again["uplink_delay_s"] == original["uplink_delay_s"]


async def test_another_schools_teacher_gets_404_and_a_driver_403(
    client: httpx.AsyncClient, world: World
) -> None:
    path = f"/api/missions/{world.ids['M']}/duplicate"
    assert (await client.post(path, headers=world.actors["teacher2"].headers)).status_code == 404
    assert (await client.post(path, headers=world.actors["student"].headers)).status_code == 403
    missing = await client.post(
        "/api/missions/999999/duplicate", headers=world.actors["admin"].headers
    )
    assert missing.status_code == 404
