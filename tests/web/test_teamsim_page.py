"""A student watches and steers a team mission in the browser, through its delay lines."""

from __future__ import annotations

import re
import time
from collections.abc import Callable
from pathlib import Path

import httpx
import psutil
from playwright.sync_api import Browser, Page, expect

from tests.web.axe import AXE, SIZES, keep_shot, overflow_px, serious_violations
from tests.web.conftest import Person
from tests.web.live import LiveServer, missing_routes
from tests.web.support import BROWSER_TESTS, save_login_state, shot

pytestmark = [*BROWSER_TESTS, missing_routes("web", "/ws/runs/{run_id}")]

STATE_WAIT_MS = 90_000  # the worker starts, then the first state crosses the downlink


def teamsim_workers(server: LiveServer) -> list[psutil.Process]:
    """The server's teamsim workers still running. One may exit between being listed and
    being asked its command line; a dying one's is empty, and a zombie is not running."""
    alive = []
    for child in psutil.Process(server.process.pid).children(recursive=True):
        try:
            if "teamsim.worker" in " ".join(child.cmdline()) and (
                child.status() != psutil.STATUS_ZOMBIE
            ):
                alive.append(child)
        except psutil.NoSuchProcess:
            continue
    return alive


def start_team_run(
    browser: Browser,
    open_page: Callable[..., Page],
    server: LiveServer,
    teacher_api: httpx.Client,
    student: Person,
    title: str,
    tmp_path: Path,
) -> Page:
    """A team mission (case 1, seed 2, 40x real time) for a class of `student`, whose page
    shows the run started from its missions page once the first state has come down."""
    klass = teacher_api.post("/api/classes", json={"name": f"{title} class"}).json()
    added = teacher_api.post(f"/api/classes/{klass['id']}/members", json={"user_id": student.id})
    assert added.status_code == 201, added.text
    yard_id = teacher_api.get("/api/yards").json()["items"][0]["id"]
    mission = teacher_api.post(
        "/api/missions",
        json={
            "title": title,
            "kind": "teamsim",
            "yard_id": yard_id,
            "rover_id": None,
            "uplink_delay_s": 1,
            "downlink_delay_s": 1,
            "class_ids": [klass["id"]],
            "params": {"case": 1, "seed": 2, "speed": 40, "interval_s": 10},
        },
    )
    assert mission.status_code == 201, mission.text
    state = save_login_state(
        browser, server.url, student.username, student.password, tmp_path / "s.json"
    )
    page = open_page(state, bypass_csp=True)  # axe-core goes in as an inline script
    page.goto("/#/missions")
    page.get_by_role("button", name=f"Start run of {title}").click()
    expect(page.get_by_text(re.compile(r"Simulated time .* \(case 1, seed 2"))).to_be_visible(
        timeout=STATE_WAIT_MS
    )
    return page


def end_run(page: Page, server: LiveServer) -> None:
    page.get_by_role("button", name="End run").click()
    page.get_by_role("button", name="Really end this run?").click()
    expect(page.get_by_role("status").filter(has_text="The run has ended")).to_be_visible()
    deadline = time.monotonic() + 60
    while teamsim_workers(server):
        assert time.monotonic() < deadline, "a worker outlived its run"
        time.sleep(0.1)


def test_a_student_watches_and_steers_a_team_mission(
    browser: Browser,
    open_page: Callable[..., Page],
    server: LiveServer,
    teacher_api: httpx.Client,
    make_student: Callable[..., Person],
    unique: Callable[[str], str],
    tmp_path: Path,
) -> None:
    student = make_student(display_name="Sally Ride")
    klass = teacher_api.post("/api/classes", json={"name": unique("Team")}).json()
    added = teacher_api.post(f"/api/classes/{klass['id']}/members", json={"user_id": student.id})
    assert added.status_code == 201, added.text
    yard_id = teacher_api.get("/api/yards").json()["items"][0]["id"]
    title = unique("Map the hall")
    mission = teacher_api.post(
        "/api/missions",
        json={
            "title": title,
            "kind": "teamsim",
            "yard_id": yard_id,
            "rover_id": None,
            "uplink_delay_s": 1,
            "downlink_delay_s": 1,
            "class_ids": [klass["id"]],
            "params": {"case": 1, "seed": 2, "speed": 40, "interval_s": 10},
        },
    )
    assert mission.status_code == 201, mission.text
    state = save_login_state(
        browser, server.url, student.username, student.password, tmp_path / "s.json"
    )

    page = open_page(state, bypass_csp=True)  # axe-core goes in as an inline script
    page.goto("/#/missions")
    page.get_by_role("button", name=f"Start run of {title}").click()
    expect(page.get_by_role("heading", name=re.compile(rf"Run \d+: {title}"))).to_be_visible()
    expect(page.get_by_text("you command the base")).to_be_visible()
    run_id = int(page.url.rsplit("/", 1)[1])

    # the state comes down the link: one team map with layers and a legend of the agents
    expect(page.get_by_text(re.compile(r"Simulated time .* \(case 1, seed 2"))).to_be_visible(
        timeout=STATE_WAIT_MS
    )
    assert teamsim_workers(server), "the run has a worker while it is active"
    team_map = page.get_by_role("img", name=re.compile(r"^Team map of the whole team: base at"))
    expect(team_map).to_be_visible()
    legend = page.get_by_role("list", name="Agents on the map")
    expect(legend.get_by_role("listitem")).to_have_count(2)
    expect(legend).to_contain_text("ugv1 (ugv)")
    page.get_by_label("Map of", exact=True).select_option("ugv1")
    expect(page.get_by_role("img", name=re.compile(r"^Team map of ugv1"))).to_be_visible()
    # the map, the command form and the pool fit one desktop screen
    page.set_viewport_size({"width": 1366, "height": 900})
    for role, name in (
        ("region", "Team map"),
        ("form", "Command the team"),
        ("region", "Commands in the base's pool"),
    ):
        box = page.get_by_role(role, name=name).bounding_box()  # type: ignore[arg-type]
        assert box is not None and box["y"] < 900, f"{name} is below the screen: {box}"
    canvas = page.locator("canvas.teamsim-map").bounding_box()
    assert canvas is not None and canvas["y"] + canvas["height"] <= 900 + 1
    page.get_by_text("Link graphs, progress plots and events").click()
    expect(page.get_by_role("table", name="HF links and their rates", exact=True)).to_contain_text(
        "bit/s"
    )
    expect(
        page.get_by_role("img", name=re.compile(r"^Floor known, per agent, up to \d+ s"))
    ).to_be_visible()

    # a click on the map fills a goto; its status in the pool changes as the rover acts
    page.locator("canvas.teamsim-map").click(
        position={"x": canvas["width"] * 0.5, "y": canvas["height"] * 0.5}
    )
    expect(page.get_by_label("Command", exact=True)).to_have_value("goto")
    assert float(page.get_by_label("x [m]").input_value()) > 0
    page.get_by_label("Agent", exact=True).select_option("ugv1")
    page.get_by_role("button", name="Send command").click()
    pool = page.get_by_role("table", name="Commands, newest first")
    goto_row = pool.get_by_role("row").filter(has_text=re.compile(r"goto to [\d.]+, [\d.]+ m"))
    expect(goto_row.first).to_contain_text(re.compile("active|complete"), timeout=STATE_WAIT_MS)
    expect(
        page.get_by_role("status").filter(
            has_text=re.compile(r"goto to [\d.]+, [\d.]+ m for ugv1: ")
        )
    ).to_be_visible()
    facts = page.get_by_role("region", name="Link").locator("dl")
    expect(facts).to_contain_text("Uplink delay1 s")

    # a recall for the rover crosses the uplink and is accepted into the base's pool
    events = page.get_by_role("log", name="Events")
    page.get_by_label("Command", exact=True).select_option("recall")
    page.get_by_label("Agent", exact=True).select_option("ugv1")
    page.get_by_label("Priority", exact=True).fill("95")
    page.get_by_role("button", name="Send command").click()
    expect(page.get_by_role("status").filter(has_text="Sent: recall for ugv1")).to_be_visible()
    expect(events).to_contain_text("recall accepted into the base's pool", timeout=60_000)
    # a bad priority is refused by the server, naming the field
    page.get_by_label("Priority", exact=True).fill("150")
    page.get_by_role("button", name="Send command").click()
    expect(events).to_contain_text(
        "command refused: priority: expected an integer 0..100, got 150", timeout=60_000
    )
    shot(page, tmp_path, "teamsim")
    keep_shot(page, "student-teamsim-desktop")
    if AXE.exists():
        assert not serious_violations(page)

    page.get_by_role("button", name="End run").click()
    page.get_by_role("button", name="Really end this run?").click()
    expect(page.get_by_role("status").filter(has_text="The run has ended")).to_be_visible()
    assert teacher_api.get(f"/api/runs/{run_id}").json()["status"] == "ended"
    # the server stops it (asks, terminates after 2 s, kills after 2 more): wait for that
    deadline = time.monotonic() + 60
    while teamsim_workers(server):
        assert time.monotonic() < deadline, "a worker outlived its run"
        time.sleep(0.1)


def test_a_goto_from_the_map_shows_its_status_from_queued_to_done_on_any_screen(
    browser: Browser,
    open_page: Callable[..., Page],
    server: LiveServer,
    teacher_api: httpx.Client,
    make_student: Callable[..., Person],
    unique: Callable[[str], str],
    tmp_path: Path,
) -> None:
    """Issue 11: a goto accepted into the base's pool was never carried out. A goto behind a
    wall from everything the rover knows (case 1, seed 2: it must find the way round) goes
    sent, queued, accepted, active, complete; a goto into a wall is cancelled, saying so."""
    student = make_student(display_name="Valentina Tereshkova")
    page = start_team_run(
        browser, open_page, server, teacher_api, student, unique("Find the far room"), tmp_path
    )
    team_map = page.locator("canvas.teamsim-map")
    legend = page.get_by_role("list", name="Agents on the map")
    expect(legend.get_by_role("listitem")).to_have_count(2)

    # the map, the form and the pool are on one screen on a laptop and a tablet; a phone
    # shows them one under the other, never wider than the screen
    for size in ("desktop", "tablet", "phone"):
        width, height = SIZES[size]
        page.set_viewport_size({"width": width, "height": height})
        expect(team_map).to_be_visible()
        assert overflow_px(page) == 0, f"the page is wider than a {size} screen"
        regions = [
            page.get_by_role("region", name="Team map"),
            page.get_by_role("form", name="Command the team"),
            page.get_by_role("region", name="Commands in the base's pool"),
        ]
        if size != "phone":
            for region in regions:
                box = region.bounding_box()
                assert box is not None and box["y"] < height, f"{size}: below the screen: {box}"
            box = team_map.bounding_box()
            assert box is not None and box["y"] + box["height"] <= height + 1, (size, box)
        if AXE.exists():
            assert not serious_violations(page), size
        keep_shot(page, f"student-teamsim-{size}")
    page.set_viewport_size({"width": SIZES["desktop"][0], "height": SIZES["desktop"][1]})

    # the map takes a goto from the keyboard too: arrows move the marker, Enter picks it
    team_map.focus()
    page.keyboard.press("ArrowRight")
    page.keyboard.press("Shift+ArrowUp")
    expect(page.get_by_role("status").filter(has_text="press Enter")).to_be_visible()
    page.keyboard.press("Enter")
    expect(page.get_by_label("Command", exact=True)).to_have_value("goto")
    expect(page.get_by_label("Agent", exact=True)).to_be_focused()
    # and from the fields: a room the rover cannot see into, behind a wall it has mapped
    page.get_by_label("Agent", exact=True).select_option("ugv1")
    page.get_by_label("x [m]").fill("8.7")
    page.get_by_label("y [m]").fill("10.1")
    page.keyboard.press("Tab")
    page.get_by_role("button", name="Send command").press("Enter")
    pool = page.get_by_role("table", name="Commands, newest first")
    row = pool.get_by_role("row").filter(has_text="goto to 8.7, 10.1 m")
    expect(row).to_contain_text(re.compile(r"sent → queued"))
    expect(row).to_contain_text(
        "sent → queued → accepted → active → complete", timeout=STATE_WAIT_MS
    )
    expect(row.locator(".pool-complete")).to_have_text(re.compile("^complete"))
    page.get_by_text("Link graphs, progress plots and events").click()
    events = page.get_by_role("log", name="Events")
    expect(events).to_contain_text(re.compile(r"goto for ugv1 \(\w+\): active at"))
    expect(events).to_contain_text(re.compile(r"goto for ugv1 \(\w+\): complete at"))
    # a reload rebuilds the command's status from the state, not from this tab's memory
    page.reload()
    expect(pool.get_by_role("row").filter(has_text="goto to 8.7, 10.1 m")).to_contain_text(
        "complete", timeout=STATE_WAIT_MS
    )

    # a goto into a wall: cancelled, with the reason
    page.get_by_label("Command", exact=True).select_option("goto")
    page.get_by_label("Agent", exact=True).select_option("ugv1")
    page.get_by_label("x [m]").fill("0.7")
    page.get_by_label("y [m]").fill("0.2")
    page.get_by_role("button", name="Send command").click()
    wall = pool.get_by_role("row").filter(has_text="goto to 0.7, 0.2 m")
    expect(wall).to_contain_text("cancelled", timeout=STATE_WAIT_MS)
    expect(wall).to_contain_text("goal not reachable: it is a wall")

    # every control of the page is reached with Tab, the map among them
    page.locator("body").focus()
    reached = set()
    for _ in range(60):
        page.keyboard.press("Tab")
        reached.add(
            page.evaluate(
                """() => { const e = document.activeElement;
                    if (e.tagName === "SELECT" || e.tagName === "INPUT") return e.name;
                    return (e.getAttribute("aria-label") || e.textContent || "").trim(); }"""
            )
        )
    reached = {r.split(" of ")[0] if r.startswith("Team map") else r for r in reached}
    for control in ("Team map", "End run", "Send command", "kind", "priority", "agent"):
        assert control in reached, f"{control} is not reached by Tab: {sorted(reached)}"
    end_run(page, server)
