"""A page while its data is slow: "Loading…" stays until the view has drawn, and a load that
fails is replaced by an error naming what failed (never a blank page)."""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

import httpx
from playwright.sync_api import Page, Route, expect

from tests.web.live import missing_routes
from tests.web.support import BROWSER_TESTS, TIMEOUT_MS

pytestmark = [*BROWSER_TESTS, missing_routes("web", "/api/classes/{class_id}")]


def held_until_asked(page: Page, held: list[Route]) -> Route:
    """The first request the page's handler holds, once the page has made it."""
    deadline = time.monotonic() + TIMEOUT_MS / 1000
    while not held:
        assert time.monotonic() < deadline, "the page never asked for the held answer"
        page.wait_for_timeout(20)  # lets Playwright dispatch the route to the handler
    return held[0]


def test_loading_stays_until_the_view_draws_with_a_slow_answer(
    open_page: Callable[..., Page],
    teacher_state: Path,
    teacher_api: httpx.Client,
    unique: Callable[[str], str],
) -> None:
    name = unique("slow-class")
    made = teacher_api.post("/api/classes", json={"name": name})
    assert made.status_code == 201, made.text
    class_id = made.json()["id"]
    page = open_page(teacher_state)
    held: list[Route] = []
    page.route(f"**/api/classes/{class_id}", held.append)  # the server is slow to answer
    page.goto(f"/#/classes/{class_id}")
    answer = held_until_asked(page, held)
    # the view's module has loaded and waits for its data: the page says it is loading
    main = page.locator("#main")
    expect(main.get_by_role("status")).to_have_text("Loading…")
    expect(main).to_have_attribute("aria-busy", "true")
    answer.continue_()
    expect(main.get_by_role("heading", name=name, level=1)).to_be_visible()
    expect(main.get_by_text("Loading…")).to_have_count(0)
    expect(main).not_to_have_attribute("aria-busy", "true")


def test_a_page_that_fails_to_load_says_what_failed(
    open_page: Callable[..., Page], teacher_state: Path
) -> None:
    page = open_page(teacher_state)
    page.route("**/js/views/class-detail.js", lambda route: route.abort("failed"))
    page.goto("/#/classes/1")
    alert = page.locator("#main").get_by_role("alert")
    expect(alert).to_contain_text("Could not show this page")
    expect(alert).to_contain_text("class-detail.js")
    expect(page.locator("#main").get_by_text("Loading…")).to_have_count(0)


def test_a_failed_answer_replaces_loading_with_what_failed(
    open_page: Callable[..., Page], teacher_state: Path
) -> None:
    page = open_page(teacher_state)
    page.route("**/api/classes/1", lambda route: route.fulfill(status=503, json={}))
    page.goto("/#/classes/1")
    alert = page.locator("#main").get_by_role("alert")
    expect(alert).to_contain_text("Could not load this class: the server failed (HTTP 503)")
    expect(page.locator("#main").get_by_text("Loading…")).to_have_count(0)
