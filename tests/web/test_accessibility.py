"""Every view of the desk, the admin pages and the shell, as a teacher, an admin and an
observer, at a phone's, a tablet's and a desktop's width: axe-core finds no critical or
serious violation, nothing is wider than the screen, and a skip link leads to the content."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import httpx
import pytest
from playwright.sync_api import Browser, Page, expect

from tests.web.axe import SIZES, keep_shot, needs_axe, overflow_px, serious_violations
from tests.web.conftest import Person
from tests.web.live import LiveServer
from tests.web.support import BROWSER_TESTS, save_login_state

pytestmark = [*BROWSER_TESTS, needs_axe]


@pytest.fixture(scope="module")
def world(
    server: LiveServer,
    teacher_api: httpx.Client,
    make_student: Callable[..., Person],
    unique: Callable[[str], str],
) -> dict[str, int]:
    """A class with a student and an observer, a rover and a mission observed by the class."""
    yards = teacher_api.get("/api/yards").json()["items"]
    yard_id = next(y["id"] for y in yards if y["name"] == "mini")
    klass = teacher_api.post("/api/classes", json={"name": unique("Year 8")}).json()
    student = make_student(display_name="Mae Jemison")
    teacher_api.post(f"/api/classes/{klass['id']}/members", json={"user_id": student.id})
    rover = teacher_api.post("/api/rovers", json={"name": unique("zhurong"), "yard_id": yard_id})
    mission = teacher_api.post(
        "/api/missions",
        json={
            "title": unique("Crater survey"),
            "kind": "script",
            "yard_id": yard_id,
            "rover_id": rover.json()["id"],
            "uplink_delay_s": 3,
            "downlink_delay_s": 3,
            "windows": {"up": {"period_s": 600, "open_s": 120, "offset_s": 0}, "down": None},
            "class_ids": [klass["id"]],
        },
    )
    assert mission.status_code == 201, mission.text
    # a run the observer watches
    run = server.api(student.username, student.password).post(
        f"/api/missions/{mission.json()['id']}/runs", json={}
    )
    assert run.status_code == 201, run.text
    return {"class": klass["id"], "mission": mission.json()["id"], "run": run.json()["id"]}


@pytest.fixture(scope="module")
def observer_state(
    browser: Browser,
    server: LiveServer,
    teacher_api: httpx.Client,
    world: dict[str, int],
    unique: Callable[[str], str],
    tmp_path_factory: pytest.TempPathFactory,
) -> Path:
    username = unique("observer")
    made = teacher_api.post(
        "/api/users",
        json={"username": username, "password": "observer-pw-1", "role": "observer",
              "display_name": "Parent Observer"},
    )  # fmt: skip
    assert made.status_code == 201, made.text
    teacher_api.post(f"/api/classes/{world['class']}/members", json={"user_id": made.json()["id"]})
    path = tmp_path_factory.mktemp("observer") / "observer.json"
    return save_login_state(browser, server.url, username, "observer-pw-1", path)


TEACHER_VIEWS = [
    "",
    "classes",
    "classes/{class}",
    "students",
    "rovers",
    "missions",
    "missions/new",
    "missions/{mission}/edit",
    "overview",
]


def check_view(page: Page, route: str, name: str) -> None:
    page.goto(f"/#/{route}")
    expect(page.locator("main h1")).to_be_visible()
    expect(page.locator("main .loading")).to_have_count(0)
    page.wait_for_load_state("networkidle")
    # a view that failed to draw shows this heading (and passes axe)
    expect(page.get_by_role("heading", name="Something went wrong")).to_have_count(0)
    violations = serious_violations(page)
    assert not violations, f"#/{route}: {violations}"
    assert overflow_px(page) == 0, f"#/{route} is {overflow_px(page)} px wider than the screen"
    keep_shot(page, name)


@pytest.mark.parametrize("size", list(SIZES))
def test_every_teacher_view_passes_axe_and_fits(
    open_page: Callable[..., Page], teacher_state: Path, world: dict[str, int], size: str
) -> None:
    width, height = SIZES[size]
    page = open_page(teacher_state, bypass_csp=True)
    page.set_viewport_size({"width": width, "height": height})
    for route in TEACHER_VIEWS:
        resolved = route.format(**world)
        check_view(page, resolved, f"teacher-{(route or 'home').replace('/', '-')}-{size}")


@pytest.mark.parametrize("size", list(SIZES))
def test_the_admin_pages_pass_axe_and_fit(
    open_page: Callable[..., Page], admin_state: Path, size: str
) -> None:
    width, height = SIZES[size]
    page = open_page(admin_state, bypass_csp=True)
    page.set_viewport_size({"width": width, "height": height})
    for route in ("admin", "students", "rovers"):
        check_view(page, route, f"admin-{route}-{size}")


@pytest.mark.parametrize("size", list(SIZES))
def test_the_observer_views_pass_axe_and_fit(
    open_page: Callable[..., Page], observer_state: Path, world: dict[str, int], size: str
) -> None:
    width, height = SIZES[size]
    page = open_page(observer_state, bypass_csp=True)
    page.set_viewport_size({"width": width, "height": height})
    for route in ("", "missions", "runs", "runs/{run}"):
        name = route.replace("/{run}", "-run") or "home"
        check_view(page, route.format(**world), f"observer-{name}-{size}")


def test_the_login_page_passes_axe(open_page: Callable[..., Page]) -> None:
    page = open_page(bypass_csp=True)
    page.set_viewport_size({"width": 390, "height": 844})
    page.goto("/")
    expect(page.get_by_role("button", name="Log in")).to_be_visible()
    assert not serious_violations(page)
    assert overflow_px(page) == 0


def test_the_skip_link_is_the_first_stop_and_leads_to_the_content(
    open_page: Callable[..., Page], teacher_state: Path
) -> None:
    page = open_page(teacher_state)
    page.goto("/#/students")
    expect(page.get_by_role("heading", name="Students", exact=True)).to_be_visible()
    page.keyboard.press("Tab")
    skip = page.get_by_role("link", name="Skip to the content")
    expect(skip).to_be_focused()
    expect(skip).to_be_in_viewport()
    page.keyboard.press("Enter")
    assert page.evaluate("document.activeElement.id") == "main"
    assert page.url.endswith("#/students"), "the skip link must not change the route"
    # the next Tab lands in the content, not back in the navigation
    page.keyboard.press("Tab")
    assert page.evaluate("document.getElementById('main').contains(document.activeElement)")


def test_the_check_itself_finds_the_old_green_and_an_unfocusable_scroller(
    open_page: Callable[..., Page], teacher_state: Path
) -> None:
    """The harness would catch what the pages had: the old green (4.36:1 on white) and a
    region that scrolls but takes no focus."""
    page = open_page(teacher_state, bypass_csp=True)
    page.goto("/#/")
    expect(page.locator("main h1")).to_be_visible()
    page.evaluate(
        """() => {
            const main = document.getElementById("main");
            const old = document.createElement("p");
            old.textContent = "open";
            old.style.cssText = "color: #2b8a3e; background: #fff";
            const scroller = document.createElement("div");
            scroller.style.cssText = "overflow: auto; height: 2rem";
            scroller.innerHTML = "<p>one</p><p>two</p><p>three</p><p>four</p>";
            main.append(old, scroller);
        }"""
    )
    found = {v["id"] for v in serious_violations(page)}
    assert {"color-contrast", "scrollable-region-focusable"} <= found, found


def test_a_class_list_and_a_password_reset_work_from_the_keyboard_alone(
    open_page: Callable[..., Page], teacher_state: Path, unique: Callable[[str], str]
) -> None:
    username = unique("keys")
    page = open_page(teacher_state)
    page.goto("/#/students")
    page.get_by_label("People, one a line").focus()
    page.keyboard.type(f"{username}, Kay Board")
    create = page.get_by_role("button", name="Create accounts")
    for _ in range(12):  # Tab on through the file picker and the selects to the button
        page.keyboard.press("Tab")
        if create.evaluate("el => el === document.activeElement"):
            break
    expect(create).to_be_focused()
    page.keyboard.press("Enter")
    sheet = page.get_by_role("region", name="Logins")
    expect(sheet.get_by_role("listitem")).to_have_count(1)
    expect(page.get_by_role("heading", name="Logins")).to_be_focused()

    reset = page.get_by_role("button", name=f"Reset password of {username}")
    reset.focus()
    page.keyboard.press("Enter")
    page.keyboard.press("Enter")  # the armed button keeps the focus: a second press confirms
    expect(
        page.get_by_role("status").filter(has_text=f"New password for {username}: ")
    ).to_be_visible()
