"""The ten shipped templates, end to end: a teacher instantiates each one through the API, the
real rover daemon (`--backend sim`) drives it through the template's delay lines, and a
scripted student makes two attempts, a wrong one that fails an objective and a good one that
meets them all. The verdicts come from the stored record, the poses from the daemon's
/sim/ground_truth (the truth decides on a simulated rover).

The wrong attempt goes first, from the yard's start; the good one starts where it left the
rover (one daemon a template keeps the test fast), so the good scripts drive from there.
The team-mapping template is steered through the team-sim worker instead (below).
"""

from __future__ import annotations

import asyncio
import json
from collections.abc import AsyncIterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import httpx
import pytest
import websockets
from sqlalchemy import update

from server.app import create_app
from server.core.database import Database
from server.core.settings import Settings
from server.objectives.recorder import RecorderConfig
from server.objectives.templates import BY_SLUG, TEMPLATES
from server.runtime import runtime_of
from server.yards.models import Yard
from tests.server.link.conftest import ThreadServer, World, build_world, fresh_settings
from tests.server.live import live_server
from tests.server.objectives.curriculum import (
    DEADLINE_S,
    Classroom,
    start_daemon,
    statuses,
    until,
)
from tests.server.objectives.scripted import yard_document
from tests.server.teamsim_host.conftest import make_people, team_app
from tests.waiting import HANDSHAKE_S


@dataclass(frozen=True)
class Student:
    wrong: list[str]  # from the yard's start (1, 1), heading east
    good: list[str]  # from where the wrong attempt left the rover
    patch: dict[str, Any] = field(default_factory=dict)  # what the teacher changes, and why


FAST = "speed 0.5\n"
# The rover's wheels slip: by dead reckoning alone a goto misses by tens of centimetres after a
# few metres, by as much as the slip's draw decides. The demo's rovers drive with their
# camera's localizer, and so does this one (a goto steers on the estimate). A good attempt
# starts where the wrong one left the rover, so it scans first (lesson 9's `scan`: turn until
# localized), as a student at the joystick looks at the picture before driving on.
STUDENTS: dict[str, Student] = {
    "first-look": Student(["forward 0.3"], ["capture"]),
    "drive-to-landmark": Student(
        [FAST + "goto 3 1.4\nwait 3"], [FAST + "scan\ngoto 5.2 1.45\nwait 3"]
    ),
    # home without the yellow ball; then the ball and home
    "drive-back-5s": Student([FAST + "goto 2.5 2"], [FAST + "scan\ngoto 4 0.8", FAST + "goto 1 1"]),
    # three sides only; then back to the corner by the estimate, and the whole square in one
    # script: forward and turn are measured on the wheels, so it drives at the default speed,
    # where they slip least
    "square-by-script": Student(
        ["repeat 3 {\n  forward 1\n  turn 90\n}"],
        [FAST + "scan\ngoto 1 1\nface 0\nspeed 0.2\nrepeat 4 {\n  forward 1\n  turn 90\n}"],
    ),
    "find-the-ball": Student(
        [FAST + "goto 4.5 2\nface 0\ncapture"], [FAST + "goto 4.5 6\nface 90\ncapture"]
    ),
    # west of the rock both ways; then the slalom round its east side
    "moon-slalom": Student(
        [FAST + "goto 2.2 3\ngoto 2.2 5"],
        [FAST + "scan\ngoto 2.2 3\ngoto 3.8 3.3\ngoto 3.8 4\ngoto 3.8 4.7\ngoto 2.2 5"],
    ),
    # each script is sent at once, inside the first 20 s window of its run
    "windowed": Student([FAST + "goto 4.5 2\ngoto 4.7 5"], [FAST + "scan\ngoto 4.7 6.7"]),
    # Three minutes each way would make this test last a quarter of an hour: the teacher
    # shortens the delay (as one may, for a first try in class); the objectives stay the
    # template's, and the student still has one script.
    "mars-closest": Student(
        [FAST + "goto 1.5 5"],
        [FAST + "scan\ngoto 3 6.5"],
        patch={"uplink_delay_s": 2, "downlink_delay_s": 2},
    ),
    "localize-then-go": Student(
        [FAST + "scan\ngoto 4.5 1.5\nwait 2"], [FAST + "scan\ngoto 4.5 2.5\nwait 2"]
    ),
}


def test_every_template_but_the_team_one_has_a_student() -> None:
    assert set(STUDENTS) | {"team-mapping"} == {t.slug for t in TEMPLATES}


async def serve_world(tmp_path: Path, template: Path) -> tuple[World, ThreadServer]:
    settings = fresh_settings(tmp_path, template)
    world = await build_world(settings)
    db = Database(settings.resolved_database_url)
    try:
        async with db.transaction() as session:  # the link world's yard becomes the mini yard
            await session.execute(update(Yard).values(document=yard_document("mini")))
    finally:
        await db.dispose()
    app = create_app(settings)
    # the recorder writes what it kept every 0.1 s instead of 0.5 s: each attempt's waits for
    # its first stored poses and for its last (after the run's end) are shorter; what it keeps
    # (a sample per 0.2 s per source), and so every verdict, is as with the default
    runtime_of(app).recorder_config = RecorderConfig(flush_s=0.1)
    server = ThreadServer(app)
    world.port = await asyncio.to_thread(server.start)
    return world, server


@pytest.fixture
async def served(tmp_path: Path, migrated_template: Path) -> AsyncIterator[World]:
    world, server = await serve_world(tmp_path, migrated_template)
    yield world
    server.stop()


@pytest.mark.slow
@pytest.mark.parametrize("slug", sorted(STUDENTS))
async def test_a_template_is_failed_by_a_wrong_script_and_completed_by_a_good_one(
    served: World, tmp_path: Path, slug: str
) -> None:
    template, student = BY_SLUG[slug], STUDENTS[slug]
    async with httpx.AsyncClient(base_url=served.http, timeout=30) as http:
        room = Classroom(served, http)
        mission = await room.instantiate(slug, **student.patch)
        # the template's objectives, each with its defaults filled in
        assert len(mission["objectives"]) == len(template.objectives)
        for made, written in zip(mission["objectives"], template.objectives, strict=True):
            assert made | written == made, (made, written)
        assert mission["windows"] == template.windows
        if not student.patch:
            assert mission["uplink_delay_s"] == template.uplink_delay_s
        daemon = start_daemon(served, tmp_path, camera=True)
        try:
            wrong = await room.attempt(mission["id"], student.wrong, lambda s: "pending" not in s)
            assert "failed" in statuses(wrong) and "pending" not in statuses(wrong), wrong
            good = await room.attempt(mission["id"], student.good, lambda s: s == ["met"] * len(s))
            assert statuses(good) == ["met"] * len(template.objectives), [
                (o["status"], o["reason"]) for o in good["objectives"]
            ]
            assert good["run_id"] != wrong["run_id"] and good["pose_source"] == "truth"
        finally:
            daemon.stop()


# The team-sim worker at the template's case and seed, as fast as this machine runs it (a
# 2,000-simulated-second mission would take over three minutes at the template's 10x): the
# teacher may speed a simulation up; the objectives stay the template's.
TEAM_PARAMS = {"case": 3, "seed": 1, "speed": 1000, "interval_s": 50}


async def team_attempt(
    url: str, http: httpx.AsyncClient, student: Any, mission_id: int, command: dict[str, Any]
) -> int:
    """A run of the team mission with one command to the base, answered by the worker."""
    run = await http.post(f"/api/missions/{mission_id}/runs", headers=student.headers)
    assert run.status_code == 201, run.text
    run_id: int = run.json()["id"]
    socket_url = url.replace("http://", "ws://") + f"/ws/runs/{run_id}?token={student.token}"
    async with websockets.connect(
        socket_url, compression=None, max_size=None, open_timeout=HANDSHAKE_S
    ) as socket:
        await socket.send(json.dumps({"op": "subscribe", "topic": "/marsyard/events"}))
        frame = {"op": "publish", "id": "c1", "topic": "/teamsim/command", "msg": command}
        await socket.send(json.dumps(frame))

        async def answered() -> dict[str, Any]:
            while True:
                reply = json.loads(await socket.recv())
                msg = reply.get("msg")
                if isinstance(msg, dict) and msg.get("kind") in ("pool_changed", "refused"):
                    return msg

        answer = await asyncio.wait_for(answered(), DEADLINE_S)
        assert answer["kind"] == "pool_changed", answer
    return run_id


@pytest.mark.slow
async def test_team_mapping_is_completed_by_steering_the_base_and_failed_by_a_recall(
    settings: Settings,
) -> None:
    template = BY_SLUG["team-mapping"]
    people = await make_people(settings)
    teacher, student = people["teacher"], people["student"]
    with live_server(team_app(settings)) as url:
        async with httpx.AsyncClient(base_url=url, timeout=30) as http:
            room = await http.post(
                "/api/classes", json={"name": "team-class"}, headers=teacher.headers
            )
            class_id = room.json()["id"]
            await http.post(
                f"/api/classes/{class_id}/members",
                json={"user_id": student.id},
                headers=teacher.headers,
            )
            yards = (await http.get("/api/yards", headers=teacher.headers)).json()["items"]
            made = await http.post(
                "/api/missions",
                json={
                    "template": "team-mapping",
                    "yard_id": next(y["id"] for y in yards if y["name"] == template.yard),
                    "rover_id": None,
                    "class_ids": [class_id],
                },
                headers=teacher.headers,
            )
            assert made.status_code == 201, made.text
            mission_id = made.json()["id"]
            assert made.json()["kind"] == "teamsim" and made.json()["params"] == template.params
            patched = await http.patch(
                f"/api/missions/{mission_id}",
                json={"params": TEAM_PARAMS},
                headers=teacher.headers,
            )
            assert patched.status_code == 200, patched.text

            async def verdicts(run_id: int) -> dict[str, Any]:
                reply = await http.get(f"/api/runs/{run_id}/objectives", headers=student.headers)
                body: dict[str, Any] = reply.json()
                return body

            # wrong: every agent recalled home at once, and the run ended before the map
            wrong_id = await team_attempt(
                url, http, student, mission_id, {"kind": "recall", "priority": 100}
            )
            ended = await http.post(f"/api/runs/{wrong_id}/end", headers=student.headers)
            assert ended.status_code == 200, ended.text
            wrong = await verdicts(wrong_id)
            assert statuses(wrong) == ["failed", "failed"], wrong  # a budget fails with the goals
            assert "3D map complete" in wrong["objectives"][0]["reason"]

            # good: the drone sent to explore, then the base left to map until the 3D map is done
            good_id = await team_attempt(
                url, http, student, mission_id, {"kind": "explore", "agent": "uav1", "priority": 80}
            )
            body = await until(
                lambda: verdicts(good_id), lambda b: statuses(b)[0] == "met", DEADLINE_S * 3
            )
            assert statuses(body)[0] == "met", body
            assert body["scripts"] == 1
            ended = await http.post(f"/api/runs/{good_id}/end", headers=student.headers)
            assert ended.status_code == 200, ended.text
            assert statuses(await verdicts(good_id)) == ["met", "met"]
