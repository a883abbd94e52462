"""The page's own logic, run in Chromium against the server's: the run page computes the
communication windows itself until the live link reports, so it must agree with the delay
line's `departure_s` on when a window is open and when it next opens."""

from __future__ import annotations

import json
from collections.abc import Callable

import numpy as np
from playwright.sync_api import Page

from server.missions.windows import IntervalWindow, PeriodicWindow, departure_s
from tests.web.live import missing_routes
from tests.web.support import BROWSER_TESTS

pytestmark = [*BROWSER_TESTS, missing_routes("web")]


def random_window(rng: np.random.Generator) -> IntervalWindow | PeriodicWindow:
    if rng.random() < 0.5:
        period = float(rng.integers(10, 1000))
        return PeriodicWindow(
            period_s=period,
            open_s=float(rng.integers(1, int(period) + 1)),
            offset_s=float(rng.integers(0, 500)),
        )
    edges = np.sort(rng.choice(np.arange(0, 2000), size=2 * int(rng.integers(1, 5)), replace=False))
    return IntervalWindow(intervals=[(float(a), float(b)) for a, b in edges.reshape(-1, 2)])


def test_the_page_and_the_delay_line_agree_on_windows(open_page: Callable[..., Page]) -> None:
    rng = np.random.default_rng(20261213)
    cases = []
    for _ in range(300):
        window = random_window(rng)
        for t in [float(rng.integers(0, 3000)), float(rng.uniform(0, 3000))]:
            cases.append((window.model_dump(mode="json"), t, departure_s(window, t)))
    page = open_page()
    page.goto("/")
    answers = page.evaluate(
        """async (cases) => {
            const { windowState } = await import("/js/windows.js");
            return cases.map(([w, t]) => windowState(w, t));
        }""",
        [[w, t] for w, t, _ in cases],
    )
    for (spec, t, departs), state in zip(cases, answers, strict=True):
        case = f"window {json.dumps(spec)} at t={t}"
        assert state["open"] == (departs == t), case
        if not state["open"]:
            # closed: the page's next change is when the delay line would let a message go
            assert state["nextChange"] == departs, case
