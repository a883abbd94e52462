"""Benchmark of the console in Chromium, each figure beside its target (`--json`: one object).

Against `marsyard serve` in a subprocess with a rover on /ws/rover, in Debian's Chromium:
1. login to a working console: the student opens the link to their run, is asked to log in,
   and lands on the console; from the click on "Log in" to the first frame with the live link
   connected and the rover's first picture painted, on the page's clock (target <= 1 s). The
   way by the home page, on the test's clock (Playwright's round trips in it), is beside it;
2. camera frames per second the console paints while the rover sends 640x480 JPEGs at
   10 frames/s (target: all 10), beside those that reached the page and those sent;
3. input to paint on an ended run with 10,000 messages in its record: a click (the messages'
   pager, the map's zoom) or a replay scrub until the next frame is painted (target <= 100 ms);
4. page weight: the bytes of the HTML, CSS and modules the console loads (target < 300 KB).

The ended run's 10,000 events are sent by a test rover as fast as the server takes them: the
server is started with a rover event and frame rate of 2,000/s (the default, 50 events/s,
would take minutes to fill the record, and a backlog read at once after a stall on a loaded
machine would pass the frame burst); the rover sends until the record has them all. Nothing
else differs from `marsyard serve`, and the page reads the record
through the same endpoints. `--quick` fills 2,000 messages and measures fewer rounds.

Run: `.venv/bin/python bench/web.py [--quick] [--json]`. Timings are noisy on a shared machine.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import httpx
from playwright.sync_api import Page, sync_playwright

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from tests.web.console_support import TestRover, publishing_rover, sample_jpeg  # noqa: E402
from tests.web.live import LiveServer, start_server  # noqa: E402
from tests.web.support import CHROMIUM, CHROMIUM_ARGS  # noqa: E402

TEACHER = ("bench-teacher", "bench-teacher-pass")
STUDENT = ("bench-student", "bench-student-pass")
CAMERA = "/camera/front/image/compressed"
TOPICS = {CAMERA: "sensor_msgs/CompressedImage", "/marsyard/events": "marsyard_msgs/Event"}
# a button of the results panel, by its words
BUTTON = (
    "((words) => [...document.querySelectorAll('.results-panel button')]"
    ".find(b => b.textContent === words))"
)
# milliseconds since `start` once the next frame has been painted
PAINT = (
    "async (start) => { await new Promise(r => requestAnimationFrame(() => setTimeout(r, 0)));"
    " return performance.now() - start; }"
)


def seed(
    server: LiveServer, kind: str = "teleop"
) -> tuple[httpx.Client, dict[str, Any], dict[str, Any]]:
    """A class, the student in it, a rover and a mission; (student api, rover, run)."""
    teacher = server.api(*TEACHER)
    student = teacher.post(
        "/api/users",
        json={"username": f"{STUDENT[0]}-{kind}", "password": STUDENT[1], "role": "student"},
    ).json()
    klass = teacher.post("/api/classes", json={"name": f"Bench {kind}"}).json()
    teacher.post(f"/api/classes/{klass['id']}/members", json={"user_id": student["id"]})
    yard = next(y for y in teacher.get("/api/yards").json()["items"] if y["name"] == "mini")
    rover = teacher.post(
        "/api/rovers", json={"name": f"bench-{kind}", "yard_id": yard["id"]}
    ).json()
    mission = teacher.post(
        "/api/missions",
        json={
            "title": f"Bench {kind}",
            "kind": kind,
            "yard_id": yard["id"],
            "rover_id": rover["id"],
            "uplink_delay_s": 0,
            "downlink_delay_s": 0,
            "class_ids": [klass["id"]],
        },
    ).json()
    api = server.api(student["username"], STUDENT[1])
    run = api.post(f"/api/missions/{mission['id']}/runs", json={}).json()
    return api, rover, run


def log_in(page: Page, username: str) -> None:
    page.get_by_label("Username").fill(username)
    page.get_by_label("Password").fill(STUDENT[1])


# the console works: its live link is connected and the rover's first picture is painted
WORKING = (
    "() => document.querySelector('#console') && document.body.textContent.includes("
    "'Live link: connected.') && Number(document.querySelector('img.camera')?.dataset.painted) > 0"
)


def login_to_console(page: Page, username: str, run_id: int) -> float:
    """Seconds from the click on "Log in" to the frame that shows a working console, measured
    in the page (Playwright's own round trips are not the page's): the student opens the link
    to the run, is asked to log in first, and lands on the console."""
    page.goto(f"/#/runs/{run_id}")
    log_in(page, username)
    button = page.get_by_role("button", name="Log in")
    button.evaluate(
        "b => b.addEventListener('click', () => { window.__loginAt = performance.now(); },"
        " { once: true, capture: true })"
    )
    button.click()
    # polled once a frame: the first frame in which the console works
    elapsed = page.wait_for_function(f"() => ({WORKING})() && performance.now() - window.__loginAt")
    return float(elapsed.json_value()) / 1000


def login_via_home(page: Page, username: str, run_id: int) -> float:
    """Seconds, on the test's clock, from "Log in" to a working console by way of the home
    page (the figure before the in-page measure; it includes Playwright's round trips)."""
    page.goto("/")
    log_in(page, username)
    start = time.perf_counter()
    page.get_by_role("button", name="Log in").click()
    page.get_by_role("heading", name="What you can do").wait_for()
    page.goto(f"/#/runs/{run_id}")
    page.wait_for_function(WORKING)
    return time.perf_counter() - start


def frames_per_second(page: Page, rover: TestRover, seconds: float) -> tuple[float, float, float]:
    """(frames painted, frames that reached the page, frames the rover sent) per second over
    `seconds`."""
    counts = (
        "() => { const d = document.querySelector('img.camera').dataset;"
        " return [Number(d.painted), Number(d.received)]; }"
    )
    (painted, received), sent = page.evaluate(counts), rover.published
    start = time.monotonic()
    time.sleep(seconds)
    (painted_now, received_now), sent_now = page.evaluate(counts), rover.published
    elapsed = time.monotonic() - start
    return (
        (painted_now - painted) / elapsed,
        (received_now - received) / elapsed,
        (sent_now - sent) / elapsed,
    )


def page_weight(page: Page) -> int:
    return int(
        page.evaluate("""() => {
        const nav = performance.getEntriesByType('navigation')[0];
        const files = performance.getEntriesByType('resource')
            .filter(r => !r.name.includes('/api/'));
        return (nav ? nav.decodedBodySize : 0) + files.reduce((n, r) => n + r.decodedBodySize, 0);
    }""")
    )


def input_to_paint(page: Page, rounds: int) -> tuple[list[float], list[float]]:
    """Milliseconds from an input to the next painted frame: (clicks, replay scrubs)."""
    times: list[float] = []
    scrubs: list[float] = []
    inputs = [
        # the messages' pager (by its words: the replay's Play is a button of the panel too)
        f"{BUTTON}('Older')",
        f"{BUTTON}('Newer')",
        "document.querySelector('[aria-label=\"Zoom in\"]')",
        "document.querySelector('[aria-label=\"Zoom out\"]')",
    ]
    for i in range(rounds):
        target = inputs[i % len(inputs)]
        times.append(
            page.evaluate(
                f"async () => {{ const s = performance.now(); {target}.click();"
                f" return await ({PAINT})(s); }}"
            )
        )
        scrubs.append(
            page.evaluate(f"""async () => {{
            const slider = document.querySelector('#replay-time'); const s = performance.now();
            slider.value = String(Math.round(Number(slider.max) * {(i % 10) / 10}));
            slider.dispatchEvent(new Event('input')); return await ({PAINT})(s); }}""")
        )
    return times, scrubs


def main(quick: bool) -> dict[str, Any]:
    with tempfile.TemporaryDirectory() as folder:
        # the events of the ended run's record come fast (see the docstring)
        fast_events = {
            "MARSYARD_LINK_ROVER_EVENTS_PER_S": "2000",
            "MARSYARD_LINK_ROVER_EVENT_BURST": "4000",
            "MARSYARD_LINK_ROVER_FRAMES_PER_S": "2000",
            "MARSYARD_LINK_ROVER_FRAME_BURST": "4000",
        }
        server = start_server(Path(folder), extra_env=fast_events)
        try:
            server.cli(
                "user",
                "create",
                "--username",
                TEACHER[0],
                "--role",
                "teacher",
                stdin=f"{TEACHER[1]}\n",
            )
            _api, rover, run = seed(server)
            jpeg = sample_jpeg(640, 480)
            picture = {"header": {"frame_id": "front"}, "format": "jpeg", "data": jpeg}
            with sync_playwright() as p:
                browser = p.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
                page = browser.new_page(
                    base_url=server.url, viewport={"width": 1366, "height": 768}
                )
                with publishing_rover(
                    server, rover["token"], lambda _t: [(CAMERA, picture)], TOPICS, period_s=0.1
                ) as camera_rover:
                    logins = [login_to_console(page, f"{STUDENT[0]}-teleop", run["id"])]
                    weight = page_weight(page)
                    fps, fps_received, fps_sent = frames_per_second(
                        page, camera_rover, 4 if quick else 10
                    )
                    via_home: list[float] = []
                    for _ in range(2 if quick else 4):
                        page.close()
                        page = browser.new_page(
                            base_url=server.url, viewport={"width": 1366, "height": 768}
                        )
                        logins.append(login_to_console(page, f"{STUDENT[0]}-teleop", run["id"]))
                        page.close()
                        page = browser.new_page(
                            base_url=server.url, viewport={"width": 1366, "height": 768}
                        )
                        via_home.append(login_via_home(page, f"{STUDENT[0]}-teleop", run["id"]))

                # an ended run with 10,000 events in its record
                api2, rover2, run2 = seed(server, "script")
                count = 2_000 if quick else 10_000
                total = sent = 0

                def burst(_tick: int) -> list[tuple[str, Any]]:
                    # until the record has them all: one the server refused is sent again
                    nonlocal sent
                    batch = 150 if total < count else 0  # 300 a second
                    sent += batch
                    return [
                        (
                            "/marsyard/events",
                            {
                                "kind": "step_done",
                                "step": 0,
                                "line": 1,
                                "message": f"e{sent - batch + i}",
                                "pose": {
                                    "x": 1 + (sent - batch + i) % 400 / 100,
                                    "y": 1.0,
                                    "theta": 0.0,
                                },
                            },
                        )
                        for i in range(batch)
                    ]

                with publishing_rover(server, rover2["token"], burst, TOPICS, period_s=0.5):
                    deadline = time.monotonic() + 600
                    while time.monotonic() < deadline and total < count:
                        time.sleep(0.5)
                        total = api2.get(f"/api/runs/{run2['id']}/messages?limit=1").json()["total"]
                api2.post(f"/api/runs/{run2['id']}/end")
                page = browser.new_page(
                    base_url=server.url, viewport={"width": 1366, "height": 768}
                )
                page.goto("/")
                log_in(page, f"{STUDENT[0]}-script")
                page.get_by_role("button", name="Log in").click()
                page.get_by_role("heading", name="What you can do").wait_for()
                opened = time.perf_counter()
                page.goto(f"/#/runs/{run2['id']}")
                page.get_by_role("region", name="Results").wait_for()
                open_s = time.perf_counter() - opened
                clicks, scrubs = input_to_paint(page, 10 if quick else 30)
                paints = clicks + scrubs
                browser.close()
        finally:
            server.stop()
    return {
        "login_to_console_s": statistics.median(logins),
        "login_to_console_max_s": max(logins),
        "login_via_home_s": statistics.median(via_home),
        "camera_fps_at_10_sent": fps,
        "camera_fps_received": fps_received,
        "camera_fps_sent": fps_sent,
        "record_messages": total,
        "ended_run_open_s": open_s,
        "input_to_paint_median_ms": statistics.median(paints),
        "input_to_paint_p95_ms": sorted(paints)[int(0.95 * (len(paints) - 1))],
        "click_to_paint_max_ms": max(clicks),
        "scrub_to_paint_max_ms": max(scrubs),
        "page_weight_kb": weight / 1000,
    }


def report(figures: dict[str, Any]) -> None:
    rows = [
        ("login to a working console (median)", f"{figures['login_to_console_s']:.2f} s", "<= 1 s"),
        (
            "login to a working console (max)",
            f"{figures['login_to_console_max_s']:.2f} s",
            "<= 1 s",
        ),
        (
            "  by way of home, test's clock (median)",
            f"{figures['login_via_home_s']:.2f} s",
            "(reported)",
        ),
        (
            "camera frames painted at 10 sent",
            f"{figures['camera_fps_at_10_sent']:.1f} /s",
            "10 /s (all)",
        ),
        ("  frames that reached the page", f"{figures['camera_fps_received']:.1f} /s", "10 /s"),
        ("  frames the rover sent", f"{figures['camera_fps_sent']:.1f} /s", "10 /s"),
        ("messages in the ended run's record", str(figures["record_messages"]), ">= 10,000"),
        (
            "ended run page open (the record above)",
            f"{figures['ended_run_open_s']:.2f} s",
            "(reported)",
        ),
        ("input to paint (median)", f"{figures['input_to_paint_median_ms']:.1f} ms", "<= 100 ms"),
        ("input to paint (p95)", f"{figures['input_to_paint_p95_ms']:.1f} ms", "<= 100 ms"),
        ("click to paint (max)", f"{figures['click_to_paint_max_ms']:.1f} ms", "<= 100 ms"),
        ("replay scrub to paint (max)", f"{figures['scrub_to_paint_max_ms']:.1f} ms", "<= 100 ms"),
        ("page weight", f"{figures['page_weight_kb']:.0f} KB", "< 300 KB"),
    ]
    width = max(len(r[0]) for r in rows)
    for name, value, target in rows:
        print(f"{name:<{width}}  {value:<12}  target {target}")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="shorter runs")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args()
    if not CHROMIUM.exists():
        sys.exit(f"{CHROMIUM} is missing (apt-get install chromium)")
    figures = main(args.quick)
    if args.json:
        print(json.dumps(figures))
    else:
        report(figures)
