"""A student's run page: start a run, the link state, a script refused at its line."""

from __future__ import annotations

import re
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import httpx
import pytest
from playwright.sync_api import Browser, Page, expect

from tests.web.conftest import Person
from tests.web.live import LiveServer, missing_routes, server_routes
from tests.web.support import BROWSER_TESTS, log_in, save_login_state, shot

pytestmark = [*BROWSER_TESTS, missing_routes("web", "/api/missions/{mission_id}/runs")]

LIVE_LINK = "/ws/runs/{run_id}" in server_routes()


@dataclass
class Setup:
    student: Person
    state: Path
    class_id: int
    yard_id: int


@pytest.fixture(scope="module")
def setup(
    browser: Browser,
    server: LiveServer,
    teacher_api: httpx.Client,
    make_student: Callable[..., Person],
    unique: Callable[[str], str],
    tmp_path_factory: pytest.TempPathFactory,
) -> Iterator[Setup]:
    """A student in a class, logged in once for the module."""
    student = make_student(display_name="Mae Jemison")
    klass = teacher_api.post("/api/classes", json={"name": unique("Mission Control")}).json()
    added = teacher_api.post(f"/api/classes/{klass['id']}/members", json={"user_id": student.id})
    assert added.status_code == 201, added.text
    yards = teacher_api.get("/api/yards").json()["items"]
    yard_id = next(y["id"] for y in yards if y["name"] == "mini")
    path = tmp_path_factory.mktemp("state") / "student.json"
    save_login_state(browser, server.url, student.username, student.password, path)
    yield Setup(student, path, klass["id"], yard_id)


def make_mission(
    api: httpx.Client, setup: Setup, unique: Callable[[str], str], **fields: Any
) -> dict[str, Any]:
    """A mission with a rover of its own (a rover drives one run at a time)."""
    rover = api.post("/api/rovers", json={"name": unique("opportunity"), "yard_id": setup.yard_id})
    assert rover.status_code == 201, rover.text
    body = {
        "title": unique("Crater rim"),
        "kind": "script",
        "yard_id": setup.yard_id,
        "rover_id": rover.json()["id"],
        "uplink_delay_s": 5,
        "downlink_delay_s": 3,
        "class_ids": [setup.class_id],
        **fields,
    }
    mission = api.post("/api/missions", json=body)
    assert mission.status_code == 201, mission.text
    return dict(mission.json())


def test_a_student_starts_a_run_and_sees_the_link_state(
    open_page: Callable[..., Page],
    setup: Setup,
    teacher_api: httpx.Client,
    unique: Callable[[str], str],
    tmp_path: Path,
) -> None:
    mission = make_mission(
        teacher_api, setup, unique,
        windows={"up": {"period_s": 600, "open_s": 120, "offset_s": 0}, "down": None},
        downlink_bandwidth_bps=64000,
    )  # fmt: skip
    page = open_page(setup.state)
    page.goto("/#/missions")
    expect(page.get_by_role("heading", name="My missions")).to_be_visible()
    page.get_by_role("button", name=f"Start run of {mission['title']}").click()
    expect(
        page.get_by_role("heading", name=re.compile(rf"Run \d+: {mission['title']}"))
    ).to_be_visible()
    expect(page.get_by_text("you are driving")).to_be_visible()

    link = page.get_by_role("region", name="Link")
    facts = link.locator("dl")
    expect(facts).to_contain_text("Uplink delay5 s")
    expect(facts).to_contain_text("Downlink delay3 s")
    expect(facts).to_contain_text("Downlink windowopen · stays open")
    expect(facts).to_contain_text("Downlink bandwidth64.0 kbit/s")
    expect(facts).not_to_contain_text("Uplink bandwidth")
    # the uplink window of this mission is open for the first two minutes, counting down
    uplink = facts.locator("dt:has-text('Uplink window') + dd")
    expect(uplink).to_have_text(
        re.compile(r"^open · closes in (1 min( \d+ s)?|2 min) \(at \d\d:\d\d:\d\d\)$")
    )
    first = uplink.inner_text()
    expect(uplink).not_to_have_text(first)  # it counts down
    expect(link.get_by_role("status")).to_have_text(
        "Live link: connected."
        if LIVE_LINK
        else re.compile(r"^Live link: (connecting|not available)")
    )
    shot(page, tmp_path, "run")

    # the run is the server's, as the page says
    run_id = int(page.url.rsplit("/", 1)[1])
    run = teacher_api.get(f"/api/runs/{run_id}").json()
    assert (run["status"], run["user_id"], run["mission_id"]) == (
        "active",
        setup.student.id,
        mission["id"],
    )

    # ending it: the controls go quiet (inert), the live link closes, the server agrees
    page.get_by_role("button", name="End run").click()
    page.get_by_role("button", name="Really end this run?").click()
    expect(page.get_by_role("status").filter(has_text="The run has ended.")).to_be_visible()
    # the link stays open for what is still on its way down, then closes
    expect(link.get_by_role("status")).to_have_text(
        re.compile(
            r"^Live link: (open for what is still on its way|closed) \(the run is ended\)\.$"
        )
    )
    expect(page.get_by_role("button", name="Send script")).to_be_disabled()
    assert teacher_api.get(f"/api/runs/{run_id}").json()["status"] == "ended"


@missing_routes("/api/runs/{run_id}/objectives")
def test_a_student_sees_the_objectives_decided_when_the_run_ends(
    open_page: Callable[..., Page],
    setup: Setup,
    teacher_api: httpx.Client,
    unique: Callable[[str], str],
) -> None:
    objectives = [
        {"kind": "reach", "landmark": "red-1", "radius_m": 0.8, "title": "Park by red-1"},
        {"kind": "no_collision"},
    ]
    mission = make_mission(teacher_api, setup, unique, objectives=objectives)
    page = open_page(setup.state)
    page.goto("/#/missions")
    page.get_by_role("button", name=f"Start run of {mission['title']}").click()
    panel = page.get_by_role("region", name="Objectives")
    expect(panel).to_contain_text("0 of 2 met")
    expect(panel.get_by_role("listitem").first).to_have_text("Pending · Park by red-1")
    page.get_by_role("button", name="End run").click()
    page.get_by_role("button", name="Really end this run?").click()
    # nothing moved: the region was never reached; nothing was touched either
    expect(panel.get_by_role("listitem").first).to_contain_text(
        "Failed · Park by red-1 at", timeout=60_000
    )
    expect(panel.get_by_role("listitem").first).to_contain_text("never reached the region")
    expect(panel.get_by_role("listitem").nth(1)).to_contain_text("Met · no collision at")
    expect(panel).to_contain_text("1 of 2 met")


@missing_routes("/api/runs/{run_id}/script")
def test_a_script_with_a_typo_shows_the_error_at_its_line(
    open_page: Callable[..., Page],
    setup: Setup,
    server: LiveServer,
    teacher_api: httpx.Client,
    unique: Callable[[str], str],
    tmp_path: Path,
) -> None:
    mission = make_mission(teacher_api, setup, unique)
    student_api = server.api(setup.student.username, setup.student.password)
    run = student_api.post(f"/api/missions/{mission['id']}/runs", json={}).json()
    page = open_page(setup.state)
    page.goto(f"/#/runs/{run['id']}")

    script = page.get_by_label("Script", exact=True)
    script.fill("speed 0.2\nforwrd 1.0\nturn 90\n")
    page.get_by_role("button", name="Send script").click()
    errors = page.get_by_role("alert").filter(has_text="The server refused the script")
    expect(errors).to_contain_text("Line 2, column 1:")
    expect(errors).not_to_contain_text("Line 1,")
    expect(script).to_have_attribute("aria-invalid", "true")
    shot(page, tmp_path, "run-script-error")
    # choosing the error puts the caret at its line
    errors.get_by_role("button", name=re.compile("^Line 2, column 1")).click()
    assert script.evaluate("el => el.selectionStart") == len("speed 0.2\n")

    script.fill("speed 0.2\nforward 1.0\nturn 90\n")
    page.get_by_role("button", name="Send script").click()
    expect(page.get_by_role("status").filter(has_text="Sent as message")).to_be_visible()
    expect(errors).to_have_count(0)
    expect(script).not_to_have_attribute("aria-invalid", "true")


@missing_routes("/api/runs/{run_id}/stop")
def test_a_teacher_stops_a_run_in_an_emergency(
    open_page: Callable[..., Page],
    setup: Setup,
    server: LiveServer,
    teacher_state: Path,
    teacher_api: httpx.Client,
    unique: Callable[[str], str],
    tmp_path: Path,
) -> None:
    mission = make_mission(teacher_api, setup, unique, uplink_delay_s=600)
    student_api = server.api(setup.student.username, setup.student.password)
    run = student_api.post(f"/api/missions/{mission['id']}/runs", json={}).json()
    page = open_page(teacher_state)
    page.goto("/#/runs")
    stop = page.get_by_role("button", name=f"Emergency stop run {run['id']}")
    shot(page, tmp_path, "runs")
    # one deliberate press, no confirm step
    stop.click()
    expect(
        page.get_by_role("status").filter(has_text=f"Emergency stop sent to run {run['id']}")
    ).to_be_visible()
    # the stop bypassed the ten-minute uplink delay: the run is stopped now
    row = page.get_by_role("row").filter(
        has=page.get_by_role("link", name=f"Run {run['id']}", exact=True)
    )
    expect(row).to_contain_text("stopped (emergency)")
    assert teacher_api.get(f"/api/runs/{run['id']}").json()["status"] == "stopped"


def test_a_teacher_takes_over_a_rover_that_a_student_is_driving(
    open_page: Callable[..., Page],
    setup: Setup,
    server: LiveServer,
    teacher_state: Path,
    teacher_api: httpx.Client,
    unique: Callable[[str], str],
) -> None:
    mission = make_mission(teacher_api, setup, unique)
    student_api = server.api(setup.student.username, setup.student.password)
    students_run = student_api.post(f"/api/missions/{mission['id']}/runs", json={}).json()
    page = open_page(teacher_state)
    page.goto("/#/missions")
    page.get_by_role("button", name=f"Start run of {mission['title']}").click()
    # one driving run per rover: the page says so and offers the teacher the take-over
    notice = page.get_by_role("status").filter(
        has_text=f"Could not start a run of “{mission['title']}”"
    )
    expect(notice).to_be_visible()
    notice.get_by_role("button", name=f"Take over the rover for “{mission['title']}”").click()
    expect(
        page.get_by_role("heading", name=re.compile(rf"Run \d+: {mission['title']}"))
    ).to_be_visible()
    expect(page.get_by_text("you are driving")).to_be_visible()
    assert student_api.get(f"/api/runs/{students_run['id']}").json()["status"] == "taken_over"


def test_the_run_page_says_plainly_what_the_server_does_not_offer(
    open_page: Callable[..., Page],
    setup: Setup,
    server: LiveServer,
    teacher_api: httpx.Client,
    unique: Callable[[str], str],
) -> None:
    mission = make_mission(teacher_api, setup, unique)
    student_api = server.api(setup.student.username, setup.student.password)
    run = student_api.post(f"/api/missions/{mission['id']}/runs", json={}).json()
    page = open_page(setup.state)
    # as on a server without these yet: no messages route, a yard that fails
    page.route(
        "**/api/runs/*/messages*",
        lambda route: route.fulfill(status=404, json={"detail": "Not Found"}),
    )
    page.route(
        "**/api/yards/*", lambda route: route.fulfill(status=500, body="Internal Server Error")
    )
    page.goto(f"/#/runs/{run['id']}")
    expect(page.get_by_role("region", name="Messages")).to_contain_text(
        f"Could not load the messages: this server does not offer it yet "
        f"(GET /api/runs/{run['id']}/messages is not available)."
    )
    expect(
        page.get_by_role("alert").filter(has_text="Could not load the yard map")
    ).to_contain_text("the server failed (HTTP 500)")
    # the rest of the page works
    expect(page.get_by_role("region", name="Link").locator("dl")).to_contain_text("Uplink delay5 s")
    expect(page.get_by_role("button", name="Send script")).to_be_enabled()


def test_an_observer_watches_a_run_without_controls(
    open_page: Callable[..., Page],
    setup: Setup,
    server: LiveServer,
    teacher_api: httpx.Client,
    unique: Callable[[str], str],
) -> None:
    observer = teacher_api.post(
        "/api/users",
        json={"username": unique("observer"), "password": "observer-pass-1", "role": "observer"},
    ).json()
    watchers = teacher_api.post("/api/classes", json={"name": unique("Visitors")}).json()
    teacher_api.post(f"/api/classes/{watchers['id']}/members", json={"user_id": observer["id"]})
    mission = make_mission(teacher_api, setup, unique, observer_class_ids=[watchers["id"]])
    student_api = server.api(setup.student.username, setup.student.password)
    run = student_api.post(f"/api/missions/{mission['id']}/runs", json={}).json()

    page = open_page()
    page.goto("/")
    log_in(page, observer["username"], "observer-pass-1")
    nav = page.get_by_role("navigation", name="Main")
    nav.get_by_role("link", name="Missions").click()
    expect(page.get_by_role("cell", name=mission["title"])).to_be_visible()
    expect(page.get_by_role("button", name=re.compile("^Start run"))).to_have_count(0)
    nav.get_by_role("link", name="Runs").click()
    # one name per thing: the driver by name and the rover by its name, not "user 3"
    row = page.get_by_role("row").filter(has_text=f"Run {run['id']}")
    expect(row).to_contain_text("Mae Jemison")
    rover_name = teacher_api.get(f"/api/rovers/{mission['rover_id']}").json()["name"]
    expect(row).to_contain_text(rover_name)
    page.get_by_role("link", name=f"Run {run['id']}", exact=True).click()
    expect(page.get_by_text("you are watching")).to_be_visible()
    expect(page.get_by_text("driven by Mae Jemison")).to_be_visible()
    expect(page.get_by_role("region", name="Link").locator("dl")).to_contain_text("Uplink delay5 s")
    # read only: nothing to send, nothing to drive, nothing to stop or end
    expect(page.get_by_role("button", name="Send script")).to_have_count(0)
    expect(page.get_by_role("button", name="Forward")).to_have_count(0)
    expect(page.get_by_role("button", name=re.compile("Emergency stop|End run"))).to_have_count(0)
