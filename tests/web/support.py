"""Shared pieces of the browser tests: the skip when Chromium is missing, login, screenshots."""

from __future__ import annotations

from pathlib import Path

import pytest
from playwright.sync_api import Browser, Page, expect

CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--disable-quic",
]
# every test module: `pytestmark = BROWSER_TESTS`
BROWSER_TESTS = [
    pytest.mark.browser,
    pytest.mark.skipif(
        not CHROMIUM.exists(), reason=f"{CHROMIUM} is missing (apt-get install chromium)"
    ),
]
TIMEOUT_MS = 15_000


def log_in(page: Page, username: str, password: str) -> None:
    """Log in through the form, as a person would, and wait for the home page."""
    page.get_by_label("Username").fill(username)
    page.get_by_label("Password").fill(password)
    page.get_by_role("button", name="Log in").click()
    expect(page.get_by_role("heading", name="What you can do")).to_be_visible()


def save_login_state(browser: Browser, url: str, username: str, password: str, path: Path) -> Path:
    """Log in once and keep the cookie and the CSRF token (local storage) for later contexts."""
    context = browser.new_context(base_url=url)
    try:
        page = context.new_page()
        page.set_default_timeout(TIMEOUT_MS)
        page.goto("/")
        log_in(page, username, password)
        context.storage_state(path=path)
    finally:
        context.close()
    return path


def shot(page: Page, directory: Path, name: str) -> Path:
    """One screenshot of a view, to look at by eye."""
    path = directory / f"{name}.png"
    page.screenshot(path=path, full_page=True)
    return path
