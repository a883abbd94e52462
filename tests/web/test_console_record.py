"""The console from the run's record: an ended run rebuilt on reload (events, last pose, a
stopped clock), its results, downloads and replay; the camera, topics and inspector; the
script preview as a ghost path and a goto picked on the map."""

from __future__ import annotations

import io
import json
import re
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import httpx
import pytest
from mcap.reader import make_reader
from playwright.sync_api import Page, expect

from tests.web.console_support import (
    World,
    artifact,
    make_mission,
    publishing_rover,
    sample_jpeg,
)
from tests.web.live import LiveServer
from tests.web.support import BROWSER_TESTS

pytestmark = BROWSER_TESTS
STUDENT_NAME = "Valentina Tereshkova"  # the student of the shared `world` fixture
TOPICS = {
    "/odom": "nav_msgs/Odometry",
    "/localization/pose": "geometry_msgs/PoseWithCovarianceStamped",
    "/camera/front/image/compressed": "sensor_msgs/CompressedImage",
    "/marsyard/events": "marsyard_msgs/Event",
}


def pose_msg(x: float, y: float, var: float) -> dict[str, Any]:
    covariance = [0.0] * 36
    covariance[0], covariance[7], covariance[35] = var, var / 4, 0.01
    return {
        "header": {"frame_id": "map"},
        "pose": {
            "pose": {
                "position": {"x": x, "y": y, "z": 0.0},
                "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0},
            },
            "covariance": covariance,
        },
    }


def event(kind: str, x: float, y: float, **more: Any) -> dict[str, Any]:
    return {"kind": kind, "step": 0, "line": 2, "pose": {"x": x, "y": y, "theta": 0.0}, **more}


CAPTURE_KEY = "r9u1:0"  # the script's id and the step that took the picture


def frames(jpeg: str, capture: str) -> Callable[[int], list[tuple[str, Any]]]:
    """The rover drives along y = 0.9 from x 1.0, 0.1 m a tick, to x 1.4; it takes a picture
    at tick 4 (the full-quality JPEG, then the event), and sends the picture again every ten
    ticks (the same key: kept once), so that a server slow to listen still keeps it."""

    def at(tick: int) -> list[tuple[str, Any]]:
        x = 1.0 + min(tick, 4) / 10
        out: list[tuple[str, Any]] = [
            ("/localization/pose", pose_msg(x, 0.9, 0.04)),
            (
                "/camera/front/image/compressed",
                {"header": {"frame_id": "front"}, "format": "jpeg", "data": jpeg},
            ),
        ]
        if tick == 2:
            out.append(("/marsyard/events", event("step_done", 1.2, 0.8, message="at the rock")))
        if tick % 10 == 4:
            header = {"frame_id": f"capture:{CAPTURE_KEY}", "stamp": {"sec": 1, "nanosec": 0}}
            picture = {"header": header, "format": "jpeg", "data": capture}
            out.append(("/camera/front/image/compressed", picture))
        if tick == 4:
            capture_event = event("capture", 1.5, 1.0, camera="front", command_id="r9u1")
            out.append(("/marsyard/events", capture_event))
        return out

    return at


def wait_for_picture(api: httpx.Client, run_id: int) -> dict[str, Any]:
    """The record's first picture, once the server has kept it (within a generous deadline)."""
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        record = api.get(f"/api/runs/{run_id}/record").json()
        if record["pictures"]:
            return record["pictures"][0]
        time.sleep(0.2)
    raise AssertionError("the server kept no picture of the capture within 30 s")


def test_an_ended_run_is_rebuilt_from_its_record_with_results_and_replay(
    open_page: Callable[..., Page],
    student_state: Path,
    server: LiveServer,
    teacher_api: httpx.Client,
    world: World,
    unique: Callable[[str], str],
) -> None:
    student_api = server.api(world.student.username, world.student.password)
    mission, rover = make_mission(teacher_api, world, unique, kind="script")
    run = student_api.post(f"/api/missions/{mission['id']}/runs", json={}).json()
    page = open_page(student_state)
    capture = sample_jpeg(640, 480)
    with publishing_rover(server, rover["token"], frames(sample_jpeg(), capture), TOPICS):
        page.goto(f"/#/runs/{run['id']}")
        events = page.get_by_role("log", name="Events")
        expect(events).to_contain_text("capture · step 1 · line 2 · camera front")
        expect(page.locator("#pose-readout")).to_contain_text("Localization: x 1.40 m, y 0.90 m")
        # the camera, the topic list with rates, the inspector
        expect(
            page.get_by_role("img", name=re.compile("Latest picture from camera front"))
        ).to_be_visible()
        topics = page.get_by_role("region", name="Topic list")
        expect(
            topics.get_by_role("row").filter(has_text="/camera/front/image/compressed")
        ).to_contain_text(re.compile(r"[3-7]\.\d/s"))  # 5 a second, and a picture taken
        page.get_by_label("Inspect topic").select_option("/localization/pose")
        expect(page.get_by_label("Latest message")).to_contain_text('"covariance"')
        picture = wait_for_picture(student_api, run["id"])
        # the pose recorder keeps 5 samples a second: wait until it has the rover at rest
        deadline = time.monotonic() + 30
        while True:
            track = student_api.get(f"/api/runs/{run['id']}/record").json()["track"]
            if track.get("estimate") and track["estimate"][-1][1] == pytest.approx(1.4):
                break
            assert time.monotonic() < deadline, f"no pose at rest recorded in 30 s: {track}"
            time.sleep(0.2)
    ended = student_api.post(f"/api/runs/{run['id']}/end")
    assert ended.status_code == 200, ended.text

    page.reload()  # nothing of this tab's is kept: all from the record
    expect(events).to_contain_text("step done · step 1 · line 2 · at the rock")
    expect(events).to_contain_text("capture · step 1 · line 2 · camera front")
    # the last pose is the recorded localization's, not an event's
    expect(page.locator("#pose-readout")).to_contain_text(
        "Last known pose: x 1.40 m, y 0.90 m, heading 0°"
    )
    clock = page.get_by_role("region", name="Link").locator("dt:has-text('Run time') + dd")
    first = clock.inner_text()
    page.wait_for_timeout(2100)
    assert clock.inner_text() == first, "the clock of an ended run stands still"

    results = page.get_by_role("region", name="Results")
    expect(results).to_contain_text("Final posex 1.40 m, y 0.90 m, heading 0°")
    # the picture the script took, as the rover sent it (640 x 480, full quality)
    shown = results.get_by_role("img", name=re.compile("Picture by camera front at"))
    expect(shown).to_be_visible()
    expect(shown).to_have_attribute("src", picture["url"])
    page.wait_for_function(
        "img => img.complete && img.naturalWidth === 640", arg=shown.element_handle()
    )
    expect(results.get_by_role("region", name="Every message of the run")).to_contain_text(
        "/marsyard/events"
    )
    artifact(page, "console-results")
    with page.expect_download() as info:
        results.get_by_role("link", name="MCAP (Foxglove)").click()
    data = Path(info.value.path()).read_bytes()
    reader = make_reader(io.BytesIO(data))
    kinds = [
        json.loads(m.data).get("kind")
        for _s, c, m in reader.iter_messages()
        if c.topic == "/marsyard/events"
    ]
    assert kinds == ["step_done", "capture"]
    pictures = [m for _s, c, m in reader.iter_messages() if c.topic == "/marsyard/pictures"]
    assert len(pictures) == 1
    assert json.loads(pictures[0].data)["data"] == capture

    # the replay: back to the start, then play at 60x to the end
    slider = page.get_by_label("Replay time")
    slider.fill("0")
    replay = page.locator(".replay-clock")
    expect(replay).to_have_text(re.compile(r"^0 s of"))
    page.get_by_label("Replay speed").select_option("60")
    page.get_by_role("button", name="Play").click()
    # along the recorded localization, not from event to event
    expect(replay).to_contain_text("localization at x 1.40 m, y 0.90 m", timeout=60_000)
    expect(page.get_by_role("button", name="Play")).to_be_visible()  # it stops at the end


def test_a_preview_draws_the_path_and_flags_the_step_that_leaves_the_yard(
    open_page: Callable[..., Page],
    student_state: Path,
    server: LiveServer,
    teacher_api: httpx.Client,
    world: World,
    unique: Callable[[str], str],
) -> None:
    student_api = server.api(world.student.username, world.student.password)
    mission, _rover = make_mission(teacher_api, world, unique, kind="script")
    run = student_api.post(f"/api/missions/{mission['id']}/runs", json={}).json()
    page = open_page(student_state)
    page.goto(f"/#/runs/{run['id']}")
    script = page.get_by_label("Script", exact=True)
    script.fill("speed 0.2\n")
    # a click on the map adds a goto there: at (2 m, 2 m) of the 6 m x 8 m yard, fitted with
    # a 24 px margin and centred
    canvas = page.locator("canvas.map")
    box = canvas.bounding_box()
    assert box is not None
    scale = min((box["width"] - 48) / 6, (box["height"] - 48) / 8)
    at = {"x": box["width"] / 2 + (2 - 3) * scale, "y": box["height"] / 2 - (2 - 4) * scale}
    canvas.click(position=at)
    expect(script).to_have_value(
        re.compile(r"^speed 0\.2\ngoto (1\.9\d|2\.0\d) (1\.9\d|2\.0\d)\n$")
    )
    page.get_by_role("button", name="Preview").click()
    note = page.locator("#preview-note")
    expect(note).to_contain_text("no step hits a wall or leaves the yard")
    ghost = canvas.evaluate("c => c.toDataURL()")

    script.fill("speed 0.2\nforward 0.5\nforward 15\n")
    expect(note).to_be_empty()  # an edit clears the old preview
    page.get_by_role("button", name="Preview").click()
    expect(note).to_contain_text(re.compile(r"^Line 3 \(step 3\) would leave the yard at x"))
    expect(page.locator(".gutter .bad")).to_have_text("! 3")
    assert canvas.evaluate("c => c.toDataURL()") != ghost, "the ghost path was drawn anew"
    artifact(page, "console-preview")


def test_before_the_first_fix_the_map_says_no_fix_and_a_lost_fix_keeps_the_last_one(
    open_page: Callable[..., Page],
    student_state: Path,
    server: LiveServer,
    teacher_api: httpx.Client,
    world: World,
    unique: Callable[[str], str],
) -> None:
    """Before its first fix a rover reports its localization at (0, 0) with a standard
    deviation of 100 m: the console says there is no fix yet, not that the rover is at 0, 0;
    a fix lost later leaves the last one on the map."""
    student_api = server.api(world.student.username, world.student.password)
    mission, rover = make_mission(teacher_api, world, unique)
    run = student_api.post(f"/api/missions/{mission['id']}/runs", json={}).json()
    fixed = threading.Event()  # set by the test only after it has seen the page say so

    def at(_tick: int) -> list[tuple[str, Any]]:
        pose = pose_msg(1.2, 0.9, 0.04) if fixed.is_set() else pose_msg(0.0, 0.0, 100.0**2)
        return [("/localization/pose", pose)]

    with publishing_rover(server, rover["token"], at, TOPICS, period_s=0.2):
        page = open_page(student_state)
        page.goto(f"/#/runs/{run['id']}")
        readout = page.locator("#pose-readout")
        expect(readout).to_contain_text("Localization: no fix yet")
        expect(readout).not_to_contain_text("x 0.00 m")
        fixed.set()
        expect(readout).to_contain_text("Localization: x 1.20 m, y 0.90 m")
        fixed.clear()
        expect(readout).to_contain_text("Localization: no fix now (last fix x 1.20 m, y 0.90 m)")
