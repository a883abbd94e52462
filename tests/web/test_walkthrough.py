"""What broke when the issue's "Done when" was walked as a new user would, on `make demo`:
each with the test that would have caught it."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import httpx
import pytest
from playwright.sync_api import Browser, Page, expect

from tests.web.axe import keep_shot, needs_axe, serious_violations
from tests.web.conftest import Person
from tests.web.console_support import publishing_rover
from tests.web.live import LiveServer
from tests.web.support import BROWSER_TESTS, save_login_state

pytestmark = BROWSER_TESTS


@pytest.fixture(scope="module")
def new_teacher_state(
    browser: Browser,
    server: LiveServer,
    admin_api: httpx.Client,
    unique: Callable[[str], str],
    tmp_path_factory: pytest.TempPathFactory,
) -> Path:
    """The first teacher of a school just added: no class, no mission, no run yet."""
    school = admin_api.post("/api/schools", json={"name": unique("Fresh School")})
    assert school.status_code == 201, school.text
    username = unique("new-teacher")
    teacher = admin_api.post(
        "/api/users",
        json={
            "username": username,
            "password": "new-teacher-pass",
            "role": "teacher",
            "school_id": school.json()["id"],
            "display_name": "Mr Newton",
        },
    )
    assert teacher.status_code == 201, teacher.text
    path = tmp_path_factory.mktemp("walk") / "teacher.json"
    return save_login_state(browser, server.url, username, "new-teacher-pass", path)


@needs_axe
def test_the_live_overview_of_a_school_with_no_active_run_says_so(
    open_page: Callable[..., Page], new_teacher_state: Path
) -> None:
    """It said "Something went wrong" (the map's yard was taken from the first run)."""
    page = open_page(new_teacher_state, bypass_csp=True)
    page.goto("/#/")
    page.get_by_role("navigation", name="Main").get_by_role("link", name="Live").click()
    expect(page.locator("main h1")).not_to_have_text("Something went wrong")
    expect(page.get_by_text("No active runs.")).to_be_visible()
    assert not serious_violations(page)


def odom(x: float, y: float) -> dict[str, Any]:
    pose = {"position": {"x": x, "y": y, "z": 0.0}, "orientation": {"x": 0, "y": 0, "z": 0, "w": 1}}
    return {"header": {"frame_id": "odom"}, "pose": {"pose": pose}}


@needs_axe
def test_the_live_overview_draws_each_rover_on_its_own_yards_map(
    open_page: Callable[..., Page],
    teacher_state: Path,
    server: LiveServer,
    teacher_api: httpx.Client,
    make_student: Callable[..., Person],
    unique: Callable[[str], str],
) -> None:
    """With runs in two yards, one map (the first run's yard) showed every rover, a rover of
    the small yard drawn on the big yard's map."""
    yards = {y["name"]: y for y in teacher_api.get("/api/yards").json()["items"]}
    klass = teacher_api.post("/api/classes", json={"name": unique("Two yards")}).json()
    rovers = {}
    for yard in ("mini", "main"):
        student = make_student(display_name=f"Driver in {yard}")
        teacher_api.post(f"/api/classes/{klass['id']}/members", json={"user_id": student.id})
        rover = teacher_api.post(
            "/api/rovers", json={"name": unique(f"{yard}-rover"), "yard_id": yards[yard]["id"]}
        ).json()
        mission = teacher_api.post(
            "/api/missions",
            json={
                "title": unique(f"Walk {yard}"),
                "kind": "teleop",
                "yard_id": yards[yard]["id"],
                "rover_id": rover["id"],
                "uplink_delay_s": 0,
                "downlink_delay_s": 0,
                "class_ids": [klass["id"]],
            },
        ).json()
        api = server.api(student.username, student.password)
        run = api.post(f"/api/missions/{mission['id']}/runs", json={})
        assert run.status_code == 201, run.text
        rovers[yard] = rover
    topics = {"/odom": "nav_msgs/Odometry"}
    with (
        publishing_rover(
            server, rovers["mini"]["token"], lambda _t: [("/odom", odom(1, 1))], topics
        ),
        publishing_rover(
            server, rovers["main"]["token"], lambda _t: [("/odom", odom(3, 2))], topics
        ),
    ):
        page = open_page(teacher_state, bypass_csp=True)
        page.goto("/#/overview")
        for yard, other in (("mini", "main"), ("main", "mini")):
            region = page.get_by_role("region", name=f"Yard map: {yards[yard]['title']}")
            expect(region).to_contain_text(f"{rovers[yard]['name']} (Driver in {yard}): odometry")
            expect(region).not_to_contain_text(rovers[other]["name"])
        assert not serious_violations(page)
        keep_shot(page, "teacher-overview-two-yards")
