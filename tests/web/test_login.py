"""Logging in and out in a real browser."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import httpx
from playwright.sync_api import Page, expect

from tests.web.conftest import Person
from tests.web.live import LiveServer, missing_routes
from tests.web.support import BROWSER_TESTS, log_in, shot

pytestmark = [*BROWSER_TESTS, missing_routes("web")]


def test_wrong_password_shows_the_error_and_the_right_one_reaches_home(
    open_page: Callable[..., Page], make_student: Callable[..., Person], tmp_path: Path
) -> None:
    student = make_student(display_name="Ada Lovelace")
    page = open_page()
    page.goto("/")
    expect(page.get_by_role("heading", name="Log in to Mars Yard")).to_be_visible()
    page.get_by_label("Username").fill(student.username)
    page.get_by_label("Password").fill("not-the-password")
    page.get_by_role("button", name="Log in").click()
    expect(page.get_by_role("alert")).to_have_text("Incorrect username or password.")
    shot(page, tmp_path, "login-error")

    page.get_by_label("Password").fill(student.password)
    page.get_by_role("button", name="Log in").click()
    expect(page.get_by_role("heading", name="Welcome, Ada Lovelace")).to_be_visible()
    # a student's home offers a student's work, not a teacher's
    nav = page.get_by_role("navigation", name="Main")
    expect(nav.get_by_role("link", name="My missions")).to_be_visible()
    expect(nav.get_by_role("link", name="Classes")).to_have_count(0)
    shot(page, tmp_path, "home-student")


def test_the_teacher_home_shows_what_a_teacher_may_do(
    open_page: Callable[..., Page], teacher_state: Path, tmp_path: Path
) -> None:
    page = open_page(teacher_state)
    page.goto("/")
    expect(page.get_by_role("heading", name="Welcome, Ms Rivera")).to_be_visible()
    for name in ["Classes", "Students", "Rovers", "Missions", "Runs"]:
        expect(page.get_by_role("main").get_by_role("link", name=name)).to_be_visible()
    shot(page, tmp_path, "home-teacher")


def test_logout_returns_to_login_and_the_old_cookie_no_longer_works(
    open_page: Callable[..., Page], make_student: Callable[..., Person], server: LiveServer
) -> None:
    student = make_student()
    page = open_page()
    page.goto("/")
    log_in(page, student.username, student.password)
    cookies = {c["name"]: c["value"] for c in page.context.cookies()}
    assert "marsyard_session" in cookies
    assert httpx.get(f"{server.url}/api/me", cookies=cookies).status_code == 200

    page.get_by_role("button", name="Log out").click()
    expect(page.get_by_role("heading", name="Log in to Mars Yard")).to_be_visible()
    expect(page.get_by_role("status").filter(has_text="You have logged out.")).to_be_visible()
    assert httpx.get(f"{server.url}/api/me", cookies=cookies).status_code == 401
    # a page that needs a login sends the visitor to the login form
    page.goto("/#/missions")
    expect(page.get_by_role("heading", name="Log in to Mars Yard")).to_be_visible()


def test_a_session_that_ends_elsewhere_sends_the_page_to_login_saying_so(
    open_page: Callable[..., Page], make_student: Callable[..., Person], server: LiveServer
) -> None:
    student = make_student()
    page = open_page()
    page.goto("/")
    log_in(page, student.username, student.password)
    # the same session logged out from elsewhere (another tab, an expiry)
    cookies = {c["name"]: c["value"] for c in page.context.cookies()}
    csrf = page.evaluate("localStorage.getItem('marsyard.csrf')")
    logout = httpx.post(
        f"{server.url}/api/auth/logout", cookies=cookies, headers={"X-CSRF-Token": csrf}
    )
    assert logout.status_code == 204, logout.text
    page.get_by_role("navigation", name="Main").get_by_role("link", name="My runs").click()
    expect(page.get_by_role("heading", name="Log in to Mars Yard")).to_be_visible()
    expect(
        page.get_by_role("status").filter(has_text="Your session has ended; please log in again.")
    ).to_be_visible()
    # logging in again returns to the page that was wanted
    log_in_again = page.get_by_role("button", name="Log in")
    page.get_by_label("Username").fill(student.username)
    page.get_by_label("Password").fill(student.password)
    log_in_again.click()
    expect(page.get_by_role("heading", name="My runs")).to_be_visible()
