"""A teacher's pages: students, classes and members, rovers and their tokens, missions."""

from __future__ import annotations

import re
from collections.abc import Callable
from pathlib import Path

import httpx
from playwright.sync_api import Page, expect

from tests.web.conftest import Person
from tests.web.live import missing_routes
from tests.web.support import BROWSER_TESTS, shot

pytestmark = [
    *BROWSER_TESTS,
    missing_routes("web", "/api/classes/{class_id}/members", "/api/rovers", "/api/missions"),
]


def mini_yard_id(api: httpx.Client) -> int:
    yards = api.get("/api/yards").json()["items"]
    return next(y["id"] for y in yards if y["name"] == "mini")


def test_a_teacher_creates_a_student_and_a_class_and_adds_the_student(
    open_page: Callable[..., Page],
    teacher_state: Path,
    teacher_api: httpx.Client,
    unique: Callable[[str], str],
    tmp_path: Path,
) -> None:
    username = unique("grace")
    page = open_page(teacher_state)
    page.goto("/#/students")
    expect(page.get_by_role("heading", name="Students", exact=True)).to_be_visible()
    page.get_by_label("Username", exact=True).fill(username)
    page.get_by_label("Display name", exact=True).fill("Grace Hopper")
    page.get_by_label("Password", exact=True).fill("short")
    page.get_by_role("button", name="Create student").click()
    # the server's 422 names the field in plain words
    expect(page.get_by_role("alert")).to_contain_text("Password:")
    page.get_by_label("Password", exact=True).fill("a-long-enough-password")
    page.get_by_role("button", name="Create student").click()
    expect(
        page.get_by_role("status").filter(has_text=f"Created student Grace Hopper ({username}).")
    ).to_be_visible()
    expect(page.get_by_role("cell", name=username, exact=True)).to_be_visible()
    shot(page, tmp_path, "students")
    created = next(
        u for u in teacher_api.get("/api/users").json()["items"] if u["username"] == username
    )

    # let the student own rovers; reset the password, then log in with the new one
    page.get_by_label(f"{username} may own rovers").check()
    expect(page.get_by_role("row").filter(has_text=username).get_by_role("status")).to_have_text(
        "allowed"
    )
    assert teacher_api.get(f"/api/users/{created['id']}").json()["may_own_rovers"] is True
    # a reset gives a generated password, after one deliberate second press
    reset = page.get_by_role("button", name=f"Reset password of {username}")
    reset.click()
    reset = page.get_by_role("button", name=re.compile(f"Really give a new password.*{username}"))
    reset.click()
    shown = page.get_by_role("status").filter(has_text=f"New password for {username}: ")
    expect(shown).to_be_visible()
    fresh = shown.locator("strong").inner_text()
    login = httpx.post(
        f"{teacher_api.base_url}/api/auth/login",
        json={"username": username, "password": fresh},
    )
    assert login.status_code == 200, login.text

    class_name = unique("Rover Club")
    page.get_by_role("navigation", name="Main").get_by_role("link", name="Classes").click()
    page.get_by_label("Class name", exact=True).fill(class_name)
    page.get_by_role("button", name="Create class").click()
    expect(page.get_by_role("heading", name=class_name, level=1)).to_be_visible()
    expect(page.get_by_text("No members yet.")).to_be_visible()
    page.get_by_label("Student", exact=True).select_option(
        label=f"Grace Hopper ({username}), student"
    )
    page.get_by_role("button", name="Add to class").click()
    expect(
        page.get_by_role("status").filter(has_text=f"Added {username} to {class_name}.")
    ).to_be_visible()
    members = page.get_by_role("table", name=f"Members of {class_name}")
    expect(members.get_by_role("cell", name=username, exact=True)).to_be_visible()
    shot(page, tmp_path, "class-members")

    # what the page shows is what the server stored
    class_id = int(page.url.rsplit("/", 1)[1])
    stored = teacher_api.get(f"/api/classes/{class_id}/members").json()["items"]
    assert [m["username"] for m in stored] == [username]


def test_a_teacher_registers_a_rover_and_sees_its_token_once(
    open_page: Callable[..., Page],
    teacher_state: Path,
    unique: Callable[[str], str],
    tmp_path: Path,
) -> None:
    name = unique("curiosity")
    page = open_page(teacher_state, permissions=["clipboard-read", "clipboard-write"])
    page.goto("/#/rovers")
    page.get_by_label("Rover name", exact=True).fill(name)
    page.get_by_label("Yard", exact=True).select_option(label="Mini Mars Yard (virtual)")
    page.get_by_role("button", name="Register rover").click()

    panel = page.get_by_role("region", name=f"Token for {name}")
    expect(panel.get_by_role("alert")).to_contain_text("shown only once")
    token = panel.get_by_label("Rover token", exact=True).input_value()
    assert len(token) >= 20
    panel.get_by_role("button", name="Copy token").click()
    expect(panel.get_by_role("status")).to_have_text("Copied.")
    assert page.evaluate("navigator.clipboard.readText()") == token
    expect(page.get_by_role("cell", name=name, exact=True)).to_be_visible()
    shot(page, tmp_path, "rovers-token")

    # once: after a reload the token is nowhere on the page, the rover still listed
    page.reload()
    expect(page.get_by_role("cell", name=name, exact=True)).to_be_visible()
    assert token not in page.content()
    expect(page.get_by_label("Rover token", exact=True)).to_have_count(0)


def test_a_teacher_creates_a_mission(
    open_page: Callable[..., Page],
    teacher_state: Path,
    teacher_api: httpx.Client,
    make_student: Callable[..., Person],
    unique: Callable[[str], str],
    tmp_path: Path,
) -> None:
    yard_id = mini_yard_id(teacher_api)
    rover = teacher_api.post("/api/rovers", json={"name": unique("spirit"), "yard_id": yard_id})
    assert rover.status_code == 201, rover.text
    klass = teacher_api.post("/api/classes", json={"name": unique("Period 3")}).json()
    title = unique("Find the red sphere")

    page = open_page(teacher_state)
    page.goto("/#/missions")
    page.get_by_role("link", name="New mission").click()
    page.get_by_label("Title", exact=True).fill(title)
    page.get_by_label("Description", exact=True).fill("Drive to the red sphere and take a picture.")
    page.get_by_label("Kind", exact=True).select_option("script")
    page.get_by_label("Yard", exact=True).select_option(label="Mini Mars Yard (virtual)")
    page.get_by_label("Rover", exact=True).select_option(label=rover.json()["name"])
    page.get_by_label("Uplink delay (s)").fill("20")
    page.get_by_label("Downlink delay (s)").fill("15")
    page.get_by_label("Uplink schedule").select_option(label="Opens periodically")
    page.get_by_label("Uplink period (s)").fill("600")
    page.get_by_label("Uplink open for (s)").fill("120")
    page.get_by_label("Downlink schedule").select_option(label="Open at listed times")
    page.get_by_label("Downlink open intervals (s)").fill("300-60")
    page.get_by_label(klass["name"], exact=True).check()
    page.get_by_role("button", name="Create mission").click()
    # the server refuses the backwards interval, and the page says which field is wrong
    alert = page.get_by_role("alert").filter(has_text="Could not create the mission")
    expect(alert).to_contain_text("Windows › downlink")
    shot(page, tmp_path, "mission-form-error")

    page.get_by_label("Downlink open intervals (s)").fill("0-60, 300-360")
    page.get_by_text("More link settings").click()
    page.get_by_label("Downlink bandwidth (bit/s)").fill("20000")
    page.get_by_label("Message time to live (s)").fill("3600")
    page.get_by_role("button", name="Create mission").click()
    expect(page.get_by_role("status").filter(has_text="Mission created.")).to_be_visible()
    row = page.get_by_role("row").filter(has_text=title)
    expect(row).to_contain_text("20 s / 15 s")
    expect(row).to_contain_text("up: open 2 min every 10 min")
    shot(page, tmp_path, "missions")

    stored = next(
        m for m in teacher_api.get("/api/missions").json()["items"] if m["title"] == title
    )
    assert stored["kind"] == "script"
    assert stored["rover_id"] == rover.json()["id"]
    assert stored["class_ids"] == [klass["id"]]
    assert stored["windows"]["up"] == {"period_s": 600, "open_s": 120, "offset_s": 0}
    assert stored["windows"]["down"] == {"intervals": [[0, 60], [300, 360]]}
    assert (stored["uplink_bandwidth_bps"], stored["downlink_bandwidth_bps"]) == (None, 20000)
    assert stored["message_ttl_s"] == 3600
    assert re.fullmatch(r"\d+", str(stored["id"]))
