"""The console as a student drives by it: hold to drive (mouse, touch, keyboard) on the real
sim rover, the emergency stop seen on both pages at once, a lost link, a refused second run,
focus after a refused script."""

from __future__ import annotations

import re
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import httpx
import pytest
from playwright.sync_api import Page, expect

from tests.web.console_support import (
    LinkCutter,
    World,
    make_mission,
    publishing_rover,
    sim_rover,
)
from tests.web.live import LiveServer
from tests.web.support import BROWSER_TESTS, hold_until_sent

pytestmark = BROWSER_TESTS
STUDENT_NAME = "Sally Ride"  # the student of the shared `world` fixture
ROVER_TOPICS = {"/odom": "nav_msgs/Odometry", "/marsyard/events": "marsyard_msgs/Event"}


@pytest.fixture
def student_api(server: LiveServer, world: World) -> httpx.Client:
    return server.api(world.student.username, world.student.password)


def heading_deg(page: Page) -> float:
    text = page.locator("#pose-readout").inner_text()
    found = re.search(r"Odometry: x [-\d.]+ m, y [-\d.]+ m, heading (\d+)°", text)
    assert found, text
    return float(found.group(1))


def sent_in_the_press(page: Page, label: str, at_least: int) -> int:
    """The commands the page says the press that ended sent: the `at_least` it was held for,
    and the few more a loaded machine sends before the release reaches the page."""
    status = page.get_by_role("region", name="Drive").get_by_role("status")
    expect(status).to_contain_text(f"{label}: ")
    expect(status).to_contain_text("commands sent in that press")
    found = re.search(rf"{label}: (\d+) commands sent in that press", status.inner_text())
    assert found, status.inner_text()
    sent = int(found.group(1))
    assert at_least <= sent <= at_least + 8, status.inner_text()  # from zero, each press
    return sent


def settled_heading(page: Page) -> float:
    """The heading once the odometry shows the rover standing still (a second unchanged)."""
    deadline = time.monotonic() + 60
    last = heading_deg(page)
    while True:
        page.wait_for_timeout(1000)
        now = heading_deg(page)
        if now == last:
            return now
        assert time.monotonic() < deadline, "the rover did not come to rest"
        last = now


def connected(page: Page) -> None:
    expect(page.get_by_role("region", name="Link").get_by_role("status")).to_have_text(
        "Live link: connected."
    )


@pytest.fixture
def sim_run(
    server: LiveServer,
    teacher_api: httpx.Client,
    student_api: httpx.Client,
    world: World,
    unique: Callable[[str], str],
    tmp_path: Path,
) -> Iterator[int]:
    """A teleop run of the student's on a rover driven by the real sim daemon."""
    mission, rover = make_mission(teacher_api, world, unique)
    run = student_api.post(f"/api/missions/{mission['id']}/runs", json={}).json()
    with sim_rover(server, rover, tmp_path):
        yield run["id"]


@pytest.mark.slow
def test_holding_turn_left_turns_the_sim_rover_and_the_pad_stays_put(
    open_page: Callable[..., Page], student_state: Path, sim_run: int
) -> None:
    page = open_page(student_state)
    page.goto(f"/#/runs/{sim_run}")
    connected(page)
    expect(page.locator("#pose-readout")).to_contain_text("Odometry:", timeout=30_000)
    before = heading_deg(page)
    turn = page.get_by_role("button", name="Turn left")
    box = turn.bounding_box()
    assert box is not None
    turn.hover()
    page.mouse.down()
    hold_until_sent(page, "Turn left", 5)
    during = turn.bounding_box()
    hold_until_sent(page, "Turn left", 10)
    page.mouse.up()
    # the layout did not move under the pressed button, and the press counted its own commands
    assert during is not None and (during["x"], during["y"]) == (box["x"], box["y"])
    sent = sent_in_the_press(page, "Turn left", 10)
    turned = (settled_heading(page) - before) % 360
    # each command is 0.2 s of turning at the sim's 45°/s, and the deadman's last half second
    # follows the last one: 10 commands are about 90°; the broken pad gave 18°
    assert 60 <= turned <= (sent * 0.2 + 0.5) * 45 + 20, (before, turned, sent)

    # the next press counts from zero
    page.keyboard.down("ArrowUp")
    hold_until_sent(page, "Forward", 3)
    page.keyboard.up("ArrowUp")
    sent_in_the_press(page, "Forward", 3)


def test_touch_and_keys_hold_to_drive_and_letting_go_stops(
    open_page: Callable[..., Page],
    student_state: Path,
    server: LiveServer,
    teacher_api: httpx.Client,
    student_api: httpx.Client,
    world: World,
    unique: Callable[[str], str],
) -> None:
    mission, rover = make_mission(teacher_api, world, unique)
    run = student_api.post(f"/api/missions/{mission['id']}/runs", json={}).json()
    with publishing_rover(server, rover["token"], lambda _tick: [], ROVER_TOPICS) as fake:
        page = open_page(student_state, has_touch=True)
        page.goto(f"/#/runs/{run['id']}")
        connected(page)
        back = page.get_by_role("button", name="Back")
        box = back.bounding_box()
        assert box is not None
        cdp = page.context.new_cdp_session(page)
        point = {"x": box["x"] + box["width"] / 2, "y": box["y"] + box["height"] / 2}
        cdp.send("Input.dispatchTouchEvent", {"type": "touchStart", "touchPoints": [point]})
        hold_until_sent(page, "Back", 6)
        cdp.send("Input.dispatchTouchEvent", {"type": "touchEnd", "touchPoints": []})
        sent_in_the_press(page, "Back", 6)

        # W on the page (not in a text field) drives forward while held
        page.locator("h1").click()
        page.keyboard.down("w")
        hold_until_sent(page, "Forward", 4)
        page.keyboard.up("w")
        sent_in_the_press(page, "Forward", 4)
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and fake.velocities()[-1:] != [(0.0, 0.0)]:
            time.sleep(0.1)
        velocities = fake.velocities()
        assert velocities.count((-0.2, 0.0)) >= 5, velocities
        assert velocities.count((0.2, 0.0)) >= 3, velocities
        assert velocities[-1] == (0.0, 0.0), "letting go sends a stop"
        # typing in the script does not drive
        sent = len(velocities)
        page.get_by_label("Script", exact=True).press("w")
        page.wait_for_timeout(400)
        assert len(fake.velocities()) == sent


def test_the_emergency_stop_shows_on_both_pages_at_once_and_what_is_in_flight_arrives(
    open_page: Callable[..., Page],
    student_state: Path,
    teacher_state: Path,
    server: LiveServer,
    teacher_api: httpx.Client,
    student_api: httpx.Client,
    world: World,
    unique: Callable[[str], str],
) -> None:
    # the stop's page changes must show long before anything can cross the 12 s downlink
    mission, rover = make_mission(teacher_api, world, unique, downlink_delay_s=12)
    run = student_api.post(f"/api/missions/{mission['id']}/runs", json={}).json()
    with publishing_rover(server, rover["token"], lambda _tick: [], ROVER_TOPICS) as fake:
        student = open_page(student_state)
        student.goto(f"/#/runs/{run['id']}")
        connected(student)
        teacher = open_page(teacher_state)
        teacher.goto(f"/#/runs/{run['id']}")
        connected(teacher)
        # an event leaves the rover just before the stop: twelve seconds on its way down
        fake.publish("/marsyard/events", {"kind": "step_done", "message": "last words"})
        teacher.get_by_role("button", name=f"Emergency stop run {run['id']}").click()
        started = time.monotonic()
        for page in (teacher, student):
            expect(page.locator("#console-banner")).to_contain_text(
                "Emergency stop at", timeout=8000
            )
            expect(page.locator("#run-status")).to_have_text("stopped (emergency)")
        assert time.monotonic() - started < 8.0  # at once, not through the downlink
        expect(student.get_by_role("button", name="Forward")).to_be_disabled()
        expect(teacher.get_by_role("button", name=re.compile("Emergency stop"))).to_have_count(0)
        # the links stayed open: what was on its way down still arrives, on both pages
        for page in (teacher, student):
            expect(page.get_by_role("log", name="Events")).to_contain_text(
                "last words", timeout=60_000
            )
    assert teacher_api.get(f"/api/runs/{run['id']}").json()["status"] == "stopped"


def test_a_lost_link_shows_at_the_pad_disables_it_and_clears_when_back(
    open_page: Callable[..., Page],
    student_state: Path,
    server: LiveServer,
    teacher_api: httpx.Client,
    student_api: httpx.Client,
    world: World,
    unique: Callable[[str], str],
) -> None:
    mission, rover = make_mission(teacher_api, world, unique)
    run = student_api.post(f"/api/missions/{mission['id']}/runs", json={}).json()
    with publishing_rover(server, rover["token"], lambda _tick: [], ROVER_TOPICS):
        page = open_page(student_state)
        cutter = LinkCutter(page)
        page.goto(f"/#/runs/{run['id']}")
        connected(page)
        forward = page.get_by_role("button", name="Forward")
        expect(forward).to_be_enabled()
        cutter.cut()
        banner = page.locator("#console-banner")
        expect(banner).to_contain_text("Live link lost")
        expect(forward).to_be_disabled()
        status = page.get_by_role("region", name="Drive").get_by_role("status")
        expect(status).to_have_text(re.compile("live link is down"))
        expect(status).to_have_class(re.compile(r"\bbad\b"))
        # the notice is where the person looks: above the pad, in view
        assert banner.bounding_box()["y"] < forward.bounding_box()["y"]  # type: ignore[index]
        cutter.restore()
        connected(page)  # the client retries after a second
        expect(banner).to_be_empty()
        expect(forward).to_be_enabled()
        expect(status).to_have_text("Ready.")


def test_a_second_run_of_ones_own_rover_is_an_error_that_offers_the_run(
    open_page: Callable[..., Page],
    student_state: Path,
    teacher_api: httpx.Client,
    student_api: httpx.Client,
    world: World,
    unique: Callable[[str], str],
) -> None:
    mission, _rover = make_mission(teacher_api, world, unique)
    run = student_api.post(f"/api/missions/{mission['id']}/runs", json={}).json()
    page = open_page(student_state)
    page.goto("/#/missions")
    page.get_by_role("button", name=f"Start run of {mission['title']}").click()
    notice = page.get_by_text(f"your own run {run['id']} is still driving this rover")
    expect(notice).to_be_visible()
    expect(notice).to_have_class(re.compile(r"\balert\b"))
    expect(notice).to_be_focused()
    notice.get_by_role("link", name=f"Open your run {run['id']}").click()
    expect(page).to_have_url(re.compile(rf"#/runs/{run['id']}$"))
    expect(page.get_by_text("you are driving")).to_be_visible()


def test_focus_goes_to_the_error_list_after_a_refused_script(
    open_page: Callable[..., Page],
    student_state: Path,
    teacher_api: httpx.Client,
    student_api: httpx.Client,
    world: World,
    unique: Callable[[str], str],
) -> None:
    mission, _rover = make_mission(teacher_api, world, unique, kind="script")
    run = student_api.post(f"/api/missions/{mission['id']}/runs", json={}).json()
    page = open_page(student_state)
    page.goto(f"/#/runs/{run['id']}")
    page.get_by_label("Script", exact=True).fill("forward 1\nspeeed 2\n")
    page.get_by_role("button", name="Send script").click()
    issues = page.locator("#script-issues")
    expect(issues).to_contain_text("Line 2, column 1")
    expect(issues).to_be_focused()
    page.keyboard.press("Tab")  # the next stop is the first error's button
    expect(issues.get_by_role("button", name=re.compile("^Line 2"))).to_be_focused()


# Headless Chromium has no gamepad: the page's Gamepad API is given one whose stick the test
# pushes (only `navigator.getGamepads` is replaced; the console's own code reads it as usual).
FAKE_GAMEPAD = """
window.__stick = [0, 0];
navigator.getGamepads = () => [{ connected: true, axes: window.__stick, buttons: [] }];
"""


def test_a_gamepad_stick_drives_while_pushed(
    open_page: Callable[..., Page],
    student_state: Path,
    server: LiveServer,
    teacher_api: httpx.Client,
    student_api: httpx.Client,
    world: World,
    unique: Callable[[str], str],
) -> None:
    mission, rover = make_mission(teacher_api, world, unique)
    run = student_api.post(f"/api/missions/{mission['id']}/runs", json={}).json()
    with publishing_rover(server, rover["token"], lambda _tick: [], ROVER_TOPICS) as fake:
        page = open_page(student_state)
        page.add_init_script(FAKE_GAMEPAD)
        page.goto(f"/#/runs/{run['id']}")
        connected(page)
        page.evaluate(
            "() => { window.__stick = [0, -1]; dispatchEvent(new Event('gamepadconnected')); }"
        )
        hold_until_sent(page, "Forward", 4)
        page.evaluate("() => { window.__stick = [0, 0]; }")
        sent_in_the_press(page, "Forward", 4)
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and fake.velocities()[-1:] != [(0.0, 0.0)]:
            time.sleep(0.1)
        velocities = fake.velocities()
        assert velocities.count((0.2, 0.0)) >= 3, velocities
        assert velocities[-1] == (0.0, 0.0), "letting the stick go sends a stop"
