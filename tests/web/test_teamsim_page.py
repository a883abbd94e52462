"""A student watches and steers a team mission in the browser, through its delay lines."""

from __future__ import annotations

import re
from collections.abc import Callable
from pathlib import Path

import httpx
import psutil
from playwright.sync_api import Browser, Page, expect

from tests.web.conftest import Person
from tests.web.live import LiveServer, missing_routes
from tests.web.support import BROWSER_TESTS, save_login_state, shot

pytestmark = [*BROWSER_TESTS, missing_routes("web", "/ws/runs/{run_id}")]

STATE_WAIT_MS = 45_000  # the worker starts, then the first state crosses the downlink


def teamsim_workers(server: LiveServer) -> list[psutil.Process]:
    children = psutil.Process(server.process.pid).children(recursive=True)
    return [c for c in children if "teamsim.worker" in " ".join(c.cmdline())]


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

    page = open_page(state)
    page.goto("/#/missions")
    page.get_by_role("button", name=f"Start run of {title}").click()
    expect(page.get_by_role("heading", name=re.compile(rf"Run \d+: {title}"))).to_be_visible()
    expect(page.get_by_text("you command the base")).to_be_visible()
    run_id = int(page.url.rsplit("/", 1)[1])

    # the state comes down the link: maps of each agent, link graphs, progress
    expect(page.get_by_text(re.compile(r"Simulated time .* \(case 1, seed 2"))).to_be_visible(
        timeout=STATE_WAIT_MS
    )
    expect(page.get_by_role("img", name=re.compile(r"^Maps of ugv1: knows \d+%"))).to_be_visible()
    expect(page.get_by_role("img", name=re.compile(r"^Maps of base"))).to_be_visible()
    expect(page.get_by_role("table", name="HF links and their rates", exact=True)).to_contain_text(
        "bit/s"
    )
    expect(
        page.get_by_role("img", name=re.compile(r"^Floor known, per agent, up to \d+ s"))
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
    expect(events).to_contain_text("recall accepted into the base's pool", timeout=20_000)
    # a bad priority is refused by the server, naming the field
    page.get_by_label("Priority", exact=True).fill("150")
    page.get_by_role("button", name="Send command").click()
    expect(events).to_contain_text(
        "command refused: priority: expected an integer 0..100, got 150", timeout=20_000
    )
    shot(page, tmp_path, "teamsim")
    assert teamsim_workers(server), "the run has a worker while it is active"

    page.get_by_role("button", name="End run").click()
    page.get_by_role("button", name="Really end this run?").click()
    expect(page.get_by_role("status").filter(has_text="The run has ended")).to_be_visible()
    assert teacher_api.get(f"/api/runs/{run_id}").json()["status"] == "ended"
    psutil.wait_procs(teamsim_workers(server), timeout=10)
    assert not [p for p in teamsim_workers(server) if p.status() != psutil.STATUS_ZOMBIE]
