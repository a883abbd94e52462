"""A rover started with the command its page prints comes online; the live overview shows
its run (rover, driver, link, pose on the yard's map) and lets the teacher take it over."""

from __future__ import annotations

import re
import shlex
import subprocess
import sys
from collections.abc import Callable, Iterator
from pathlib import Path

import httpx
import pytest
from playwright.sync_api import Page, expect

from tests.web.axe import keep_shot
from tests.web.conftest import Person
from tests.web.live import REPO, LiveServer
from tests.web.support import BROWSER_TESTS

pytestmark = BROWSER_TESTS

ONLINE_WAIT_MS = 60_000  # the daemon imports numpy and OpenCV on a shared machine


@pytest.fixture
def daemons() -> Iterator[list[subprocess.Popen[bytes]]]:
    started: list[subprocess.Popen[bytes]] = []
    yield started
    for process in started:
        process.terminate()
        try:
            process.wait(timeout=15)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()


def test_the_printed_command_starts_the_rover_and_the_overview_follows_its_run(
    open_page: Callable[..., Page],
    teacher_state: Path,
    teacher_api: httpx.Client,
    server: LiveServer,
    make_student: Callable[..., Person],
    unique: Callable[[str], str],
    daemons: list[subprocess.Popen[bytes]],
    tmp_path: Path,
) -> None:
    name = unique("sojourner")
    page = open_page(teacher_state)
    page.goto("/#/rovers")
    page.get_by_label("Rover name", exact=True).fill(name)
    page.get_by_label("Yard", exact=True).select_option(label="Mini Mars Yard (virtual)")
    page.get_by_role("button", name="Register rover").click()
    panel = page.get_by_role("region", name=f"Token for {name}")
    token = panel.get_by_label("Rover token", exact=True).input_value()
    config = panel.locator("[data-file='rover.json']").inner_text()
    command = panel.locator("[data-command='start']").inner_text()
    assert "--backend sim" in command and f"--rover {name}" in command
    assert '"yard":"mini"' in config.replace(" ", "")

    # exactly as printed, in a folder holding the two files it names
    (tmp_path / "rover.token").write_text(token)
    (tmp_path / "rover.json").write_text(config)
    argv = shlex.split(command)
    assert argv[0] == "marsyard-rover"
    log = (tmp_path / "daemon.log").open("wb")
    daemons.append(
        subprocess.Popen(
            [sys.executable, "-m", "rover_agent.cli", *argv[1:]],
            cwd=tmp_path,
            stdout=log,
            stderr=subprocess.STDOUT,
            env={**server.env, "PYTHONPATH": str(REPO)},
        )
    )
    panel.get_by_role("button", name="I have saved it").click()
    row = page.get_by_role("row").filter(has_text=name)
    expect(row.get_by_text("online", exact=True)).to_be_visible(timeout=ONLINE_WAIT_MS)
    assert daemons[0].poll() is None, (tmp_path / "daemon.log").read_text()
    rover = next(r for r in teacher_api.get("/api/rovers").json()["items"] if r["name"] == name)
    assert rover["online"] is True and rover["last_seen_at"]

    # a student drives it; the teacher's overview shows the run
    student = make_student(display_name="Valentina Tereshkova")
    klass = teacher_api.post("/api/classes", json={"name": unique("Cosmos")}).json()
    teacher_api.post(f"/api/classes/{klass['id']}/members", json={"user_id": student.id})
    mission = teacher_api.post(
        "/api/missions",
        json={
            "title": unique("Overview drive"),
            "kind": "teleop",
            "yard_id": rover["yard_id"],
            "rover_id": rover["id"],
            "uplink_delay_s": 0.5,
            "downlink_delay_s": 0.5,
            "class_ids": [klass["id"]],
        },
    ).json()
    student_api = server.api(student.username, student.password)
    run = student_api.post(f"/api/missions/{mission['id']}/runs", json={})
    assert run.status_code == 201, run.text

    page.get_by_role("navigation", name="Main").get_by_role("link", name="Live").click()
    runs = page.get_by_role("table", name="Active runs")
    line = runs.get_by_role("row").filter(has_text=name)
    # the driver by the one name the runs pages use too
    expect(line.get_by_role("cell", name="Valentina Tereshkova", exact=True)).to_be_visible()
    expect(line).to_contain_text(re.compile(r"up open, down open"), timeout=ONLINE_WAIT_MS)
    expect(line).to_contain_text(re.compile(r"(true pose|odometry): \d"), timeout=ONLINE_WAIT_MS)
    expect(
        page.get_by_role("img", name="Map of Mini Mars Yard with its active rovers")
    ).to_be_visible()
    legend = page.get_by_role("region", name="Yard map: Mini Mars Yard")
    expect(legend).to_contain_text(name)
    keep_shot(page, "teacher-overview")

    take = line.get_by_role("button", name=f"Take over {name} from Valentina Tereshkova")
    take.click()
    line.get_by_role("button", name=re.compile("^Really take")).click()
    expect(page).to_have_url(re.compile(r"#/runs/\d+$"))
    taken = teacher_api.get(f"/api/runs/{run.json()['id']}").json()
    assert taken["status"] != "active"
