"""One name per thing, everywhere: every page, as a student, a teacher, an admin and an
observer, names a rover, a driver, a yard and a class by its name, never by a number, and by
the same name on every page (and passes axe-core)."""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import httpx
import pytest
from playwright.sync_api import Browser, Page, expect

from tests.web.conftest import Person
from tests.web.console_support import axe_problems
from tests.web.live import LiveServer
from tests.web.support import BROWSER_TESTS, save_login_state

pytestmark = BROWSER_TESTS

# a thing named by its number: "rover 3", "user 12", "yard 1", "class 4", "school 2"
BY_NUMBER = re.compile(r"\b(rover|user|yard|class|school|driver|student|person) #?\d+\b", re.I)


@dataclass
class Things:
    rover: str
    driver: str
    yard: str
    klass: str
    active_run: int
    ended_run: int
    mission: int
    class_id: int
    states: dict[str, Path]


@pytest.fixture(scope="module")
def things(
    browser: Browser,
    server: LiveServer,
    teacher_api: httpx.Client,
    make_student: Callable[..., Person],
    unique: Callable[[str], str],
    admin: Person,
    tmp_path_factory: pytest.TempPathFactory,
) -> Things:
    yards = teacher_api.get("/api/yards").json()["items"]
    yard = next(y for y in yards if y["name"] == "mini")
    klass = teacher_api.post("/api/classes", json={"name": unique("Year 9 Names")}).json()
    student = make_student(display_name="Nina Names")
    observer = make_student(role="observer", display_name="Olga Observer")
    for person in (student, observer):
        added = teacher_api.post(f"/api/classes/{klass['id']}/members", json={"user_id": person.id})
        assert added.status_code == 201, added.text
    rover = teacher_api.post(
        "/api/rovers", json={"name": unique("curiosity"), "yard_id": yard["id"]}
    ).json()
    missions = [
        teacher_api.post(
            "/api/missions",
            json={
                "title": unique(title),
                "kind": "teleop",
                "yard_id": yard["id"],
                "rover_id": rover["id"],
                "uplink_delay_s": 1,
                "downlink_delay_s": 1,
                "class_ids": [klass["id"]],
            },
        ).json()
        for title in ("Names ended", "Names active")
    ]
    student_api = server.api(student.username, student.password)
    ended = student_api.post(f"/api/missions/{missions[0]['id']}/runs", json={}).json()
    assert student_api.post(f"/api/runs/{ended['id']}/end").status_code == 200
    active = student_api.post(f"/api/missions/{missions[1]['id']}/runs", json={}).json()
    assert "id" in active, active
    folder = tmp_path_factory.mktemp("names")
    states = {
        role: save_login_state(browser, server.url, username, password, folder / f"{role}.json")
        for role, username, password in (
            ("student", student.username, student.password),
            ("observer", observer.username, observer.password),
            ("teacher", "ms-rivera", "teacher-pass-1"),
            ("admin", admin.username, admin.password),
        )
    }
    return Things(
        rover=rover["name"],
        driver="Nina Names",
        yard=yard["title"],
        klass=klass["name"],
        active_run=active["id"],
        ended_run=ended["id"],
        mission=missions[1]["id"],
        class_id=klass["id"],
        states=states,
    )


# route -> the names the page must show
PAGES = {
    "student": {
        "": [],
        "missions": ["rover", "yard"],
        "runs": ["rover"],
        "runs/{active_run}": ["rover"],
        "runs/{ended_run}": ["rover"],
    },
    "observer": {
        "": [],
        "missions": ["rover", "yard"],
        "runs": ["rover", "driver"],
        "runs/{active_run}": ["rover", "driver"],
    },
    "teacher": {
        "": [],
        "classes": ["klass"],
        "classes/{class_id}": ["klass", "driver"],
        "students": ["driver", "klass"],
        "rovers": ["rover", "yard"],
        "missions": ["rover", "yard"],
        "missions/{mission}/edit": ["rover", "yard", "klass"],
        "overview": ["rover", "driver"],
        "runs": ["rover", "driver"],
        "runs/{active_run}": ["rover", "driver"],
        "runs/{ended_run}": ["rover", "driver"],
    },
    "admin": {
        "": [],
        "admin": ["rover", "yard"],
        "students": ["driver"],
        "rovers": ["rover", "yard"],
        "runs": ["rover", "driver"],
    },
}


def page_text(page: Page) -> str:
    """What the page says: its text and the values of its chosen options."""
    return page.evaluate(
        """() => [document.body.innerText, ...[...document.querySelectorAll('select')]
                    .map(s => s.selectedOptions[0]?.text ?? '')].join('\\n')"""
    )


@pytest.mark.parametrize("role", list(PAGES))
def test_every_page_names_things_by_their_one_name(
    open_page: Callable[..., Page], things: Things, role: str
) -> None:
    page = open_page(things.states[role])
    problems: list[str] = []
    for route, expected in PAGES[role].items():
        path = route.format(**vars(things))
        page.goto(f"/#/{path}")
        expect(page.locator("main h1")).to_be_visible()
        expect(page.locator("main .loading")).to_have_count(0)
        for thing in expected:  # each list draws when its answers come
            name = getattr(things, thing)
            try:
                expect(page.locator("body")).to_contain_text(name, timeout=15_000)
            except AssertionError:
                problems.append(f"#/{path} does not name the {thing} {name!r}")
        page.wait_for_load_state("networkidle")
        text = page_text(page)
        for found in sorted({m.group(0) for m in BY_NUMBER.finditer(text)}):
            problems.append(f"#/{path} says {found!r}")
        problems += [f"#/{path}: {problem}" for problem in axe_problems(page)]
    assert not problems, f"as {role}:\n" + "\n".join(problems)
