"""What broke when the issue's "Done when" was walked as a new user would, on `make demo`:
each with the test that would have caught it."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import httpx
import pytest
from playwright.sync_api import Browser, Page, expect

from tests.web.axe import needs_axe, serious_violations
from tests.web.live import LiveServer
from tests.web.support import BROWSER_TESTS, save_login_state

pytestmark = BROWSER_TESTS

ADMIN = ("walk-admin", "walk-admin-pass")


@pytest.fixture(scope="module")
def new_teacher_state(
    browser: Browser,
    server: LiveServer,
    unique: Callable[[str], str],
    tmp_path_factory: pytest.TempPathFactory,
) -> Path:
    """The first teacher of a school just added: no class, no mission, no run yet."""
    server.cli(
        "user", "create", "--username", ADMIN[0], "--role", "admin", stdin=f"{ADMIN[1]}\n"
    )  # fmt: skip
    admin: httpx.Client = server.api(*ADMIN)
    school = admin.post("/api/schools", json={"name": unique("Fresh School")})
    assert school.status_code == 201, school.text
    username = unique("new-teacher")
    teacher = admin.post(
        "/api/users",
        json={
            "username": username,
            "password": "new-teacher-pass",
            "role": "teacher",
            "school_id": school.json()["id"],
            "display_name": "Mr Newton",
        },
    )
    assert teacher.status_code == 201, teacher.text
    path = tmp_path_factory.mktemp("walk") / "teacher.json"
    return save_login_state(browser, server.url, username, "new-teacher-pass", path)


@needs_axe
def test_the_live_overview_of_a_school_with_no_active_run_says_so(
    open_page: Callable[..., Page], new_teacher_state: Path
) -> None:
    """It said "Something went wrong" (the map's yard was taken from the first run)."""
    page = open_page(new_teacher_state, bypass_csp=True)
    page.goto("/#/")
    page.get_by_role("navigation", name="Main").get_by_role("link", name="Live").click()
    expect(page.locator("main h1")).not_to_have_text("Something went wrong")
    expect(page.get_by_text("No active runs.")).to_be_visible()
    assert not serious_violations(page)
