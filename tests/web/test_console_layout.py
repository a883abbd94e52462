"""The console on a phone (390 px), a tablet (820 px) and a laptop (1366 px): no sideways
scrolling, the emergency stop in view, and from the tablet up the map, the camera and the
drive pad in view together; axe-core finds no critical or serious problem in its views.
Screenshots of each go to artifacts/web/."""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest
from playwright.sync_api import Page, expect
from playwright.sync_api import TimeoutError as PlaywrightTimeoutError

from tests.web.console_support import (
    SCREENS,
    World,
    artifact,
    axe_problems,
    in_view,
    make_mission,
    publishing_rover,
    sample_jpeg,
)
from tests.web.live import LiveServer
from tests.web.support import BROWSER_TESTS

pytestmark = BROWSER_TESTS
STUDENT_NAME = "Mae Carol Jemison"  # the student of the shared `world` fixture
TOPICS = {
    "/odom": "nav_msgs/Odometry",
    "/camera/front/image/compressed": "sensor_msgs/CompressedImage",
    "/marsyard/events": "marsyard_msgs/Event",
}


@pytest.fixture(scope="module")
def live_run(
    server: LiveServer, teacher_api: httpx.Client, world: World, unique: Callable[[str], str]
) -> Iterator[int]:
    """A teleop run with a rover that sends pictures, for every screen of the module."""
    student_api = server.api(world.student.username, world.student.password)
    mission, rover = make_mission(teacher_api, world, unique)
    run = student_api.post(f"/api/missions/{mission['id']}/runs", json={}).json()
    jpeg = sample_jpeg(640, 480)

    def frames(tick: int) -> list[tuple[str, Any]]:
        picture = {"header": {"frame_id": "front"}, "format": "jpeg", "data": jpeg}
        out: list[tuple[str, Any]] = [("/camera/front/image/compressed", picture)]
        if tick % 10 == 0:
            out.append(("/marsyard/events", {"kind": "step_done", "message": f"tick {tick}"}))
        return out

    with publishing_rover(server, rover["token"], frames, TOPICS, period_s=0.3):
        yield run["id"]


def no_sideways_scroll(page: Page, width: int) -> None:
    overflow = page.evaluate("() => document.documentElement.scrollWidth")
    assert overflow <= width, f"the page is {overflow} px wide on a {width} px screen"


@pytest.mark.parametrize("screen", list(SCREENS))
def test_the_console_fits_the_screen_with_map_camera_and_pad(
    open_page: Callable[..., Page], student_state: Path, live_run: int, screen: str
) -> None:
    width, height = SCREENS[screen]
    page = open_page(student_state)
    page.set_viewport_size({"width": width, "height": height})
    page.goto(f"/#/runs/{live_run}")
    expect(
        page.get_by_role("img", name="Latest picture from camera front", exact=False)
    ).to_be_visible()
    # the map sizes itself to its column once laid out (on a loaded machine, not within a
    # fixed 300 ms): a page that never stops scrolling sideways times out here
    with contextlib.suppress(PlaywrightTimeoutError):
        page.wait_for_function(
            "() => document.documentElement.scrollWidth <= innerWidth", timeout=10_000
        )
    no_sideways_scroll(page, width)
    artifact(page, f"console-{screen}")
    if screen != "phone":
        for part in ("canvas.map", ".camera-frame", ".pad"):
            assert in_view(page, part), f"{part} is not in view on the {screen}"
    else:
        # on a phone the picture and the pad come first
        assert in_view(page, ".camera-frame"), "the camera is not in view on the phone"
    assert axe_problems(page) == []


@pytest.mark.parametrize("screen", list(SCREENS))
def test_the_teachers_emergency_stop_is_in_view(
    open_page: Callable[..., Page], teacher_state: Path, live_run: int, screen: str
) -> None:
    width, height = SCREENS[screen]
    page = open_page(teacher_state)
    page.set_viewport_size({"width": width, "height": height})
    page.goto(f"/#/runs/{live_run}")
    stop = page.get_by_role("button", name=f"Emergency stop run {live_run}")
    expect(stop).to_be_visible()
    assert in_view(page, f"button[aria-label='Emergency stop run {live_run}']")
    no_sideways_scroll(page, width)
    artifact(page, f"console-teacher-{screen}")
    assert axe_problems(page) == []


@pytest.fixture(scope="module")
def ended_run(
    server: LiveServer, teacher_api: httpx.Client, world: World, unique: Callable[[str], str]
) -> int:
    """An ended script run with a script in its record, for every screen of the module."""
    student_api = server.api(world.student.username, world.student.password)
    mission, _rover = make_mission(teacher_api, world, unique, kind="script")
    run = student_api.post(f"/api/missions/{mission['id']}/runs", json={}).json()
    sent = student_api.post(f"/api/runs/{run['id']}/script", json={"text": "forward 0.5\n"})
    assert sent.status_code == 202, sent.text
    student_api.post(f"/api/runs/{run['id']}/end")
    return int(run["id"])


@pytest.mark.parametrize("screen", list(SCREENS))
def test_an_ended_runs_results_and_replay_fit_and_pass_axe(
    open_page: Callable[..., Page], student_state: Path, ended_run: int, screen: str
) -> None:
    width, height = SCREENS[screen]
    page = open_page(student_state)
    page.set_viewport_size({"width": width, "height": height})
    page.goto(f"/#/runs/{ended_run}")
    expect(page.get_by_role("region", name="Results")).to_contain_text("Messages1")
    expect(page.get_by_label("Replay time")).to_be_visible()
    no_sideways_scroll(page, width)
    artifact(page, f"results-{screen}")
    assert axe_problems(page) == []
