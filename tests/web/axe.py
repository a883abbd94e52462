"""axe-core in the page (fetched by `make test` at a pinned version), and the other checks every
view of the desk gets: no page wider than the screen, a screenshot kept for CI."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import pytest
from playwright.sync_api import Page

from tests.web.live import REPO

# `make test` fetches it (the Makefile pins the version)
AXE = next(
    iter(sorted((REPO / "tests" / "web" / "vendor").glob("axe-core-*/axe.min.js"))),
    REPO / "tests" / "web" / "vendor" / "axe-core" / "axe.min.js",
)
# CI keeps this folder (ignored by git); MARSYARD_ARTIFACTS moves it
ARTIFACTS = Path(os.environ.get("MARSYARD_ARTIFACTS", REPO / "artifacts")) / "screenshots"
SIZES = {"phone": (390, 844), "tablet": (820, 1180), "desktop": (1366, 900)}

needs_axe = pytest.mark.skipif(not AXE.exists(), reason=f"{AXE} is missing (make test fetches it)")


def serious_violations(page: Page) -> list[dict[str, Any]]:
    """axe-core's critical and serious violations on the page as it is now (the context
    must be opened with bypass_csp, as axe is added as an inline script)."""
    if not page.evaluate("typeof window.axe !== 'undefined'"):
        page.add_script_tag(path=str(AXE))
    violations: list[dict[str, Any]] = page.evaluate(
        """async () => (await axe.run(document, {resultTypes: ["violations"]})).violations
            .filter((v) => v.impact === "critical" || v.impact === "serious")
            .map((v) => ({id: v.id, impact: v.impact, help: v.help,
                          nodes: v.nodes.slice(0, 5).map((n) => n.target.join(" "))}))"""
    )
    return violations


def overflow_px(page: Page) -> int:
    """How far the page is wider than the screen (0 when it fits)."""
    width: int = page.evaluate(
        "Math.max(document.documentElement.scrollWidth, document.body.scrollWidth) - innerWidth"
    )
    return max(0, width)


def keep_shot(page: Page, name: str) -> Path:
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    path = ARTIFACTS / f"{name}.png"
    page.screenshot(path=path, full_page=True)
    return path
