"""Deleting a student with runs deactivates them: their runs and commands stay on record."""

from __future__ import annotations

from typing import Any

import httpx

from tests.server.link.conftest import World


async def test_a_student_with_a_run_is_deactivated_not_erased(world_factory: Any) -> None:
    world: World = await world_factory(uplink_delay_s=30.0)
    async with httpx.AsyncClient(base_url=world.http, timeout=60) as http:
        sent = await http.post(
            f"/api/runs/{world.run_id}/script",
            json={"text": "forward 1\n"},
            headers=world.student.headers,
        )
        assert sent.status_code == 202, sent.text
        gone = await http.delete(f"/api/users/{world.student.id}", headers=world.teacher.headers)
        assert gone.status_code == 204
        kept = await http.get(f"/api/users/{world.student.id}", headers=world.teacher.headers)
        assert kept.status_code == 200 and kept.json()["is_active"] is False
        assert (await http.get("/api/me", headers=world.student.headers)).status_code == 401
        run = await http.get(f"/api/runs/{world.run_id}", headers=world.teacher.headers)
        assert run.status_code == 200
        messages = await http.get(
            f"/api/runs/{world.run_id}/messages", headers=world.teacher.headers
        )
        assert messages.json()["total"] == 1
        # a student with nothing on record is deleted
        observer = await http.delete(
            f"/api/users/{world.observer.id}", headers=world.teacher.headers
        )
        assert observer.status_code == 204
        lookup = await http.get(f"/api/users/{world.observer.id}", headers=world.teacher.headers)
        assert lookup.status_code == 404
