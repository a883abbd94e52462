"""Shared pieces of the browser tests: the skip when Chromium is missing, login, screenshots."""

from __future__ import annotations

from dataclasses import dataclass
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


@dataclass
class Person:
    username: str
    password: str
    id: int


# every test module: `pytestmark = BROWSER_TESTS`
BROWSER_TESTS = [
    pytest.mark.browser,
    pytest.mark.skipif(
        not CHROMIUM.exists(), reason=f"{CHROMIUM} is missing (apt-get install chromium)"
    ),
]
# How long a page action or an `expect` waits for what it expects: generous, since the machine
# is shared and two test workers each drive a Chromium and a server (Playwright's own default
# for `expect` is 5 s).
TIMEOUT_MS = 30_000
expect.set_options(timeout=TIMEOUT_MS)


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


def hold_until_sent(page: Page, label: str, count: int) -> None:
    """Wait, the press held, until the page has sent `count` commands in it. A press is held
    for a number of commands, not of milliseconds: a loaded machine runs the page's 5 Hz
    timer late, and would send fewer in a fixed time."""
    page.wait_for_function(
        """([label, count]) => {
            const text = document.querySelector(".drive-status")?.textContent ?? "";
            const prefix = `${label}: `;
            if (!text.startsWith(prefix) || !text.includes("commands sent in this press")) {
                return false;
            }
            return Number.parseInt(text.slice(prefix.length), 10) >= count;
        }""",
        arg=[label, count],
    )
