"""The admin pages: schools, their teachers, the yards, and every rover with its status."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import httpx
from playwright.sync_api import Page, expect

from tests.web.axe import keep_shot
from tests.web.live import LiveServer
from tests.web.support import BROWSER_TESTS

pytestmark = BROWSER_TESTS


def test_an_admin_adds_a_school_and_its_teacher_and_sees_every_rover(
    open_page: Callable[..., Page],
    admin_state: Path,
    admin_api: httpx.Client,
    teacher_api: httpx.Client,
    server: LiveServer,
    unique: Callable[[str], str],
) -> None:
    yards = teacher_api.get("/api/yards").json()["items"]
    yard_id = next(y["id"] for y in yards if y["name"] == "mini")
    rover = unique("viking")
    assert teacher_api.post("/api/rovers", json={"name": rover, "yard_id": yard_id}).is_success
    school = unique("Lakeside School")
    teacher = unique("mr-okafor")

    page = open_page(admin_state)
    page.goto("/")
    page.get_by_role("navigation", name="Main").get_by_role("link", name="Admin").click()
    expect(page.get_by_role("heading", name="Admin", level=1)).to_be_visible()
    page.get_by_label("School name").fill(school)
    page.get_by_role("button", name="Create school").click()
    expect(
        page.get_by_role("status").filter(has_text=f"Created the school {school}.")
    ).to_be_visible()
    schools = page.get_by_role("table", name="Schools")
    expect(schools.get_by_role("row").filter(has_text=school)).to_be_visible()

    page.get_by_label("Teacher's school").select_option(label=school)
    page.get_by_label("Teacher's username").fill(teacher)
    page.get_by_label("Teacher's display name").fill("Mr Okafor")
    page.get_by_label("Teacher's password").fill("teacher-pass-9")
    page.get_by_role("button", name="Create teacher").click()
    expect(
        page.get_by_role("status").filter(has_text=f"Created the teacher Mr Okafor ({teacher}).")
    ).to_be_visible()
    teachers = page.get_by_role("table", name="Teachers and administrators")
    expect(teachers.get_by_role("row").filter(has_text=teacher)).to_contain_text(school)
    expect(page.get_by_role("table", name="Yards")).to_contain_text("Mini Mars Yard")
    rovers = page.get_by_role("table", name="Every rover")
    expect(rovers.get_by_role("row").filter(has_text=rover)).to_contain_text("never connected")
    keep_shot(page, "admin")

    # the new teacher logs in and belongs to the new school
    new_teacher = server.api(teacher, "teacher-pass-9").get("/api/me").json()
    stored = next(s for s in admin_api.get("/api/schools").json()["items"] if s["name"] == school)
    assert new_teacher["school_id"] == stored["id"] and new_teacher["role"] == "teacher"


def test_a_teacher_is_not_shown_the_admin_page(
    open_page: Callable[..., Page], teacher_state: Path
) -> None:
    page = open_page(teacher_state)
    page.goto("/#/admin")
    expect(page.get_by_role("alert")).to_have_text("Only an administrator may open this page.")
    expect(
        page.get_by_role("navigation", name="Main").get_by_role("link", name="Admin")
    ).to_have_count(0)
