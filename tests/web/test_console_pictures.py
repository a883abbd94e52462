"""The pictures a script takes, in the console: they come down the mission's downlink like any
message (held while its window is closed, then one delay late), not after a fixed delay; and
their files go when their run is deleted."""

from __future__ import annotations

import datetime as dt
import re
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import httpx
from playwright.sync_api import Page, expect

from server.runs.pictures import picture_name
from tests.web.console_support import (
    World,
    artifact,
    axe_problems,
    make_mission,
    publishing_rover,
    sample_jpeg,
)
from tests.web.live import LiveServer
from tests.web.support import BROWSER_TESTS

pytestmark = BROWSER_TESTS
STUDENT_NAME = "Sally Ride"  # the student of the shared `world` fixture
TOPICS = {
    "/camera/front/image/compressed": "sensor_msgs/CompressedImage",
    "/marsyard/events": "marsyard_msgs/Event",
}
CLOSED_S = 15.0  # the downlink is closed for the run's first seconds, then open
DELAY_S = 1.0
KEY = "r5u1:0"


def capture_frames(capture: str) -> Callable[[int], list[tuple[str, Any]]]:
    """The full-quality picture, then its capture event, once; the picture again every ten
    ticks (the same key: kept once), so that a server slow to listen still keeps it."""

    def at(tick: int) -> list[tuple[str, Any]]:
        out: list[tuple[str, Any]] = []
        if tick % 10 == 2:
            header = {"frame_id": f"capture:{KEY}", "stamp": {"sec": 1, "nanosec": 0}}
            frame = {"header": header, "format": "jpeg", "data": capture}
            out.append(("/camera/front/image/compressed", frame))
        if tick == 2:
            event = {"kind": "capture", "command_id": "r5u1", "step": 0, "line": 1}
            out.append(("/marsyard/events", {**event, "camera": "front"}))
        return out

    return at


def test_a_picture_comes_down_when_the_window_opens_and_goes_with_its_run(
    open_page: Callable[..., Page],
    student_state: Path,
    server: LiveServer,
    teacher_api: httpx.Client,
    world: World,
    unique: Callable[[str], str],
) -> None:
    student_api = server.api(world.student.username, world.student.password)
    windows = {"up": None, "down": {"period_s": 86400, "open_s": 86000, "offset_s": CLOSED_S}}
    mission, rover = make_mission(
        teacher_api, world, unique, kind="script", downlink_delay_s=DELAY_S, windows=windows
    )
    run = student_api.post(f"/api/missions/{mission['id']}/runs", json={}).json()
    started = dt.datetime.fromisoformat(run["started_at"]).timestamp()
    opens = started + CLOSED_S
    page = open_page(student_state)
    page.goto(f"/#/runs/{run['id']}")
    strip = page.get_by_role("list", name="Pictures taken")
    with publishing_rover(server, rover["token"], capture_frames(sample_jpeg(320, 240)), TOPICS):
        # the server keeps the picture at once: the teacher sees the rover as it is
        deadline = time.monotonic() + 30
        while not teacher_api.get(f"/api/runs/{run['id']}/pictures").json()["items"]:
            assert time.monotonic() < deadline, "the server kept no picture in 30 s"
            time.sleep(0.2)
        held = student_api.get(f"/api/runs/{run['id']}/pictures").json()["items"]
        jpeg = student_api.get(f"/api/runs/{run['id']}/pictures/{picture_name(KEY)}")
        if time.time() < opens:  # (a machine this slow has already passed the window)
            assert held == [], "a picture came down while the downlink window was closed"
            assert jpeg.status_code == 404, "the picture was readable before it came down"
            expect(strip.get_by_role("img")).to_have_count(0)
        # once the window opens, the capture event comes down, and its picture with it
        picture = strip.get_by_role("img", name=re.compile("Picture taken by front at"))
        expect(picture).to_be_visible(timeout=60_000)
        assert time.time() >= opens + DELAY_S, "the picture came before the window opened"
        # through the locator, not a handle: the strip may redraw the img meanwhile
        expect(picture).to_have_js_property("naturalWidth", 320)
        expect(page.get_by_role("log", name="Events")).to_contain_text("capture")
    assert not axe_problems(page)
    artifact(page, "console-picture-taken")

    # a reload draws the strip from the record: nothing of this tab's is kept
    page.reload()
    expect(strip.get_by_role("img")).to_have_count(1)

    # the run's files go with its rows (here with its mission)
    folder = server.data_dir / "pictures" / str(run["id"])
    assert any(folder.glob("*.jpg")), f"no picture file in {folder}"
    assert student_api.post(f"/api/runs/{run['id']}/end").status_code == 200
    page.close()
    answer = teacher_api.delete(f"/api/missions/{mission['id']}")
    assert answer.status_code == 204, answer.text
    deadline = time.monotonic() + 30
    while folder.exists():
        assert time.monotonic() < deadline, f"{folder} is still there 30 s after its run went"
        time.sleep(0.2)
