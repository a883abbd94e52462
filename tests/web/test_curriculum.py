"""The curriculum's "done when", walked in Chromium: `marsyard demo` (as `make demo` runs it)
seeds the ten shipped missions for the demo class and starts its simulated rovers; the
teacher adds a new student to the class; the student logs in, completes the first two
missions from the console (choose a camera and take a picture; drive to the red ball with no
delay) and sees their objectives met on each ended run; the teacher's class results show it.
"""

from __future__ import annotations

import csv
import io
import re
import subprocess
import threading
from collections.abc import Iterator
from dataclasses import dataclass

import httpx
import pytest
from playwright.sync_api import Browser, Page, expect

from server.demo import DEMO_CLASS
from server.objectives.templates import TEMPLATES
from tests.server.live import free_port
from tests.web.live import MARSYARD, REPO, STARTUP_TIMEOUT_S, server_env
from tests.web.support import BROWSER_TESTS, TIMEOUT_MS, log_in

pytestmark = [*BROWSER_TESTS, pytest.mark.slow]

LOGIN_LINE = re.compile(r"^\s+(\w+)\s+(\S+)\s+password (\S+)$")
# the run's verdicts wait for the rover: its daemon starts with the demo, on a loaded machine
RUN_TIMEOUT_MS = 120_000


@dataclass
class Demo:
    url: str
    passwords: dict[str, str]
    process: subprocess.Popen[str]


@pytest.fixture(scope="module")
def demo(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Demo]:
    """`marsyard demo` on a free port, its data (and its rovers' state files) in a temporary
    folder; its logins read from what it prints."""
    data_dir = tmp_path_factory.mktemp("demo")
    port = free_port()
    with (data_dir / "demo.stderr").open("w") as stderr:
        process = subprocess.Popen(
            [*MARSYARD, "demo", "--host", "127.0.0.1", "--port", str(port)],
            env=server_env(data_dir, port),
            cwd=REPO,
            stdout=subprocess.PIPE,
            stderr=stderr,
            text=True,
        )
    passwords: dict[str, str] = {}
    printed = threading.Event()

    def read() -> None:  # drains the demo's output for as long as it runs
        assert process.stdout is not None
        for line in process.stdout:
            if match := LOGIN_LINE.match(line.rstrip("\n")):
                passwords[match.group(2)] = match.group(3)
            if "api/docs" in line:
                printed.set()

    threading.Thread(target=read, daemon=True).start()
    try:
        if not printed.wait(STARTUP_TIMEOUT_S):
            raise AssertionError(
                f"the demo did not start: {(data_dir / 'demo.stderr').read_text()}"
            )
        yield Demo(f"http://127.0.0.1:{port}", passwords, process)
    finally:
        process.terminate()
        try:
            process.wait(timeout=30)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()


def api(demo: Demo, username: str, password: str) -> httpx.Client:
    answer = httpx.post(
        f"{demo.url}/api/auth/token", data={"username": username, "password": password}
    )
    assert answer.status_code == 200, answer.text
    token = answer.json()["access_token"]
    return httpx.Client(base_url=demo.url, headers={"Authorization": f"Bearer {token}"}, timeout=30)


def new_page(browser: Browser, demo: Demo) -> Page:
    context = browser.new_context(base_url=demo.url, viewport={"width": 1280, "height": 900})
    page = context.new_page()
    page.set_default_timeout(TIMEOUT_MS)
    return page


def run_mission(page: Page, title: str, script: str, camera: str | None, met: str) -> None:
    """From the missions page: start a run of `title`, optionally choose `camera` and wait
    for its picture, send `script`, wait for the objectives `met` ("1 of 1 met"), end the
    run, and see them met on the ended run's page."""
    page.goto("/#/missions")
    page.get_by_role("button", name=f"Start run of {title}").click()
    expect(
        page.get_by_role("heading", name=re.compile(rf"Run \d+: {re.escape(title)}"))
    ).to_be_visible()
    # the rover reports on this run's live link before the student sends anything (as a
    # student waits for the rover's status; a script sent at once may still find the rover
    # on the run just ended)
    expect(page.locator("p.lead")).to_contain_text("rover: battery", timeout=RUN_TIMEOUT_MS)
    if camera is not None:
        page.locator("#camera-choice").select_option(camera)
        expect(page.locator("img.camera")).to_be_visible(timeout=RUN_TIMEOUT_MS)
    page.locator("#script-text").fill(script)
    page.get_by_role("button", name="Send script").click()
    objectives = page.locator("section.objectives")
    # the goals are met while the run goes on; no_collision is decided when it ends
    expect(objectives.locator("li.objective.met").first).to_be_visible(timeout=RUN_TIMEOUT_MS)
    end = page.get_by_role("button", name="End run")
    end.click()
    page.get_by_role("button", name="Really end this run?").click()
    expect(page.locator("#run-status")).to_have_text(re.compile("ended", re.I))
    expect(objectives.get_by_text(met)).to_be_visible(timeout=RUN_TIMEOUT_MS)
    expect(objectives.locator("li.objective.failed")).to_have_count(0)
    # the ended run's own page, as the student finds it later, says the same
    page.reload()
    expect(page.locator("section.objectives").get_by_text(met)).to_be_visible(
        timeout=RUN_TIMEOUT_MS
    )


def test_a_new_student_completes_the_first_two_missions_and_the_teacher_sees_it(
    demo: Demo, browser: Browser
) -> None:
    teacher = api(demo, "teacher", demo.passwords["teacher"])
    missions = teacher.get("/api/missions", params={"limit": 500}).json()["items"]
    titles = {m["title"] for m in missions}
    assert {t.title for t in TEMPLATES} <= titles  # the ten, seeded by the demo
    classes = teacher.get("/api/classes").json()["items"]
    class_id = next(c["id"] for c in classes if c["name"] == DEMO_CLASS)
    made = teacher.post(
        "/api/users",
        json={"username": "newcomer", "password": "pw-newcomer-secret", "role": "student"},
    )
    assert made.status_code == 201, made.text
    added = teacher.post(f"/api/classes/{class_id}/members", json={"user_id": made.json()["id"]})
    assert added.status_code == 201, added.text

    first, second = TEMPLATES[0], TEMPLATES[1]
    student = new_page(browser, demo)
    student.goto("/")
    log_in(student, "newcomer", "pw-newcomer-secret")
    run_mission(student, first.title, "capture front", "front", "1 of 1 met")
    run_mission(student, second.title, "speed 0.5\ngoto 5.2 1.45\nwait 3", None, "2 of 2 met")
    student.context.close()

    page = new_page(browser, demo)
    page.goto("/")
    log_in(page, "teacher", demo.passwords["teacher"])
    page.goto(f"/#/classes/{class_id}")
    table = page.get_by_role("table", name=f"Results of {DEMO_CLASS}")
    for template, met in ((first, "1"), (second, "2")):
        row = table.get_by_role("row").filter(has_text="newcomer").filter(has_text=template.title)
        expect(row).to_have_count(1)
        expect(row.get_by_role("cell", name=met, exact=True).first).to_be_visible()
        expect(row.get_by_role("cell", name="true", exact=True)).to_be_visible()
    page.context.close()
    # and the CSV the teacher exports: a row per mission of the class, the two complete
    exported = teacher.get(f"/api/classes/{class_id}/results", params={"format": "csv"})
    rows = [r for r in csv.DictReader(io.StringIO(exported.text)) if r["username"] == "newcomer"]
    assert {r["mission_title"] for r in rows} == titles
    complete = {r["mission_title"] for r in rows if r["complete"] == "True"}
    assert complete == {first.title, second.title}
    teacher.close()
