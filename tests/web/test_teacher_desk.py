"""The teacher's desk: a class list at once with a printable login sheet, missions with
delay presets ("Mars today" from the planets' orbits), a timeline of the windows, observer
classes by name, edit and duplicate."""

from __future__ import annotations

import re
from collections.abc import Callable
from pathlib import Path

import httpx
import pytest
from playwright.sync_api import Page, expect

from tests.web.axe import keep_shot
from tests.web.live import LiveServer
from tests.web.support import BROWSER_TESTS

pytestmark = BROWSER_TESTS

NAMES = [
    "Ana López", "Ben Okafor", "Chen Wei", "Dara O'Neill", "Emil Novak", "Fatima Zahra",
    "Gus Grissom", "Hana Sato", "Ivan Petrov", "Jo March", "Kofi Mensah", "Lena Berg",
    "Mo Salah", "Nia Long", "Omar Haddad", "Pia Koch", "Quinn Ray", "Rosa Parks", "Sam Tan",
    "Tove Jansson", "Uma Rao", "Vik Das", "Wen Li", "Xena Cruz", "Yuri Gagarin",
]  # fmt: skip


def test_a_teacher_adds_a_class_of_25_from_a_pasted_list_and_prints_their_logins(
    open_page: Callable[..., Page],
    teacher_state: Path,
    teacher_api: httpx.Client,
    unique: Callable[[str], str],
) -> None:
    klass = teacher_api.post("/api/classes", json={"name": unique("Year 7")}).json()
    tag = unique("c")  # usernames never repeat on one server
    lines = [f"{n.split()[0].lower()}.{tag}, {n}" for n in NAMES[:24]]
    lines.append(NAMES[24])  # a bare name: the username is made from it
    page = open_page(teacher_state)
    page.goto("/#/students")
    page.get_by_label("People, one a line").fill("username, display name\n" + "\n".join(lines))
    page.get_by_label("Into class").select_option(label=klass["name"])
    page.evaluate("() => { window.printed = 0; window.print = () => { window.printed += 1; }; }")
    page.get_by_role("button", name="Create accounts").click()

    sheet = page.get_by_role("region", name=f"Logins for {klass['name']}")
    expect(sheet.get_by_role("listitem")).to_have_count(25)
    expect(sheet).to_contain_text("Ana López")
    expect(sheet).to_contain_text("yuri.gagarin")
    ana = sheet.get_by_role("listitem").filter(has_text="Ana López")
    password = ana.locator(".secret").nth(1).inner_text()
    sheet.get_by_role("button", name="Print login sheet").click()
    assert page.evaluate("window.printed") == 1
    # printed, only the sheet shows: no forms, no navigation, no buttons
    page.emulate_media(media="print")
    expect(page.get_by_role("button", name="Create accounts")).to_be_hidden()
    expect(page.get_by_role("navigation", name="Main")).to_be_hidden()
    expect(sheet.get_by_role("listitem").first).to_be_visible()
    expect(sheet.get_by_role("button", name="Print login sheet")).to_be_hidden()
    keep_shot(page, "teacher-login-sheet-print")
    page.emulate_media(media="screen")

    login = httpx.post(
        f"{teacher_api.base_url}/api/auth/login",
        json={"username": f"ana.{tag}", "password": password},
    )
    assert login.status_code == 200, login.text
    members = teacher_api.get(f"/api/classes/{klass['id']}/members").json()
    assert members["total"] == 25
    assert "Yuri Gagarin" in {m["display_name"] for m in members["items"]}


def test_a_list_with_a_taken_name_creates_nobody_and_names_it(
    open_page: Callable[..., Page],
    teacher_state: Path,
    teacher_api: httpx.Client,
    unique: Callable[[str], str],
) -> None:
    fresh = unique("fresh")
    page = open_page(teacher_state)
    page.goto("/#/students")
    # a CSV file chosen instead of pasting fills the list
    csv = f"{fresh},Fresh Face\nms-rivera,Taken Name\nbad name!,Some One\n"
    page.get_by_label("Or a CSV file").set_input_files(
        files=[{"name": "class.csv", "mimeType": "text/csv", "buffer": csv.encode()}]
    )
    expect(page.get_by_label("People, one a line")).to_have_value(re.compile(fresh))
    page.get_by_role("button", name="Create accounts").click()
    alert = page.get_by_role("alert").filter(has_text="Nothing was created")
    expect(alert).to_contain_text('line 3: "bad name!"')
    page.get_by_label("People, one a line").fill(f"{fresh},Fresh Face\nms-rivera,Taken Name")
    page.get_by_role("button", name="Create accounts").click()
    alert = page.get_by_role("alert").filter(has_text="Could not create the accounts")
    expect(alert).to_contain_text("'ms-rivera' is already taken")
    users = {u["username"] for u in teacher_api.get("/api/users?limit=500").json()["items"]}
    assert fresh not in users


def test_mars_today_is_the_light_time_of_the_date(
    open_page: Callable[..., Page], teacher_state: Path
) -> None:
    """Against known distances (JPL Horizons): closest approach 2003-08-27, 0.3727 AU; the
    opposition of 2018, 0.3850 AU on 07-31; 2020-10-06, 0.4149 AU; conjunction 2021-10-08,
    about 2.63 AU."""
    page = open_page(teacher_state)
    page.goto("/#/")
    distances = page.evaluate(
        """async () => {
            const lt = await import("/js/views/light-time.js");
            const days = ["2003-08-27T10:00:00Z", "2018-07-31T08:00:00Z",
                          "2020-10-06T14:00:00Z", "2021-10-08T00:00:00Z"];
            return days.map((d) => new Date(d))
                .map((d) => [lt.earthMarsDistanceAu(d), lt.marsLightTimeS(d)]);
        }"""
    )
    for (au, seconds), expected in zip(distances, [0.3727, 0.3850, 0.4149, 2.63], strict=True):
        assert au == pytest.approx(expected, rel=0.01)
        assert seconds == pytest.approx(au * 499.004784, rel=1e-9)
    assert distances[0][1] == pytest.approx(186, abs=2)  # about 3 min at closest
    assert distances[3][1] == pytest.approx(1312, abs=15)  # about 22 min at farthest


def test_a_teacher_makes_a_mars_today_mission_previews_its_windows_edits_and_duplicates_it(
    open_page: Callable[..., Page],
    teacher_state: Path,
    teacher_api: httpx.Client,
    unique: Callable[[str], str],
) -> None:
    yards = teacher_api.get("/api/yards").json()["items"]
    yard_id = next(y["id"] for y in yards if y["name"] == "mini")
    rover = teacher_api.post(
        "/api/rovers", json={"name": unique("perseverance"), "yard_id": yard_id}
    )
    drivers = teacher_api.post("/api/classes", json={"name": unique("Drivers")}).json()
    watchers = teacher_api.post("/api/classes", json={"name": unique("Parents")}).json()
    title = unique("Mars today drive")

    page = open_page(teacher_state)
    page.goto("/#/missions/new")
    page.get_by_label("Title", exact=True).fill(title)
    page.get_by_label("Yard", exact=True).select_option(label="Mini Mars Yard (virtual)")
    page.get_by_label("Rover", exact=True).select_option(label=rover.json()["name"])
    preset = page.get_by_label("Delay preset")
    options = preset.locator("option").all_inner_texts()
    assert "Moon (1.3 s)" in options and "Mars at farthest (22 min)" in options
    preset.select_option("mars-today")
    assert next(o for o in options if o.startswith("Mars today"))
    today_s = page.evaluate(
        """async () => Math.round(
            (await import('/js/views/light-time.js')).marsLightTimeS(new Date()))"""
    )
    assert 180 <= today_s <= 1340
    expect(page.get_by_label("Uplink delay (s)")).to_have_value(str(today_s))
    expect(page.get_by_label("Downlink delay (s)")).to_have_value(str(today_s))

    # the timeline: the uplink open 2 min every 10 min, three times in the first half hour
    page.get_by_label("Uplink schedule").select_option(label="Opens periodically")
    page.get_by_label("Uplink period (s)").fill("600")
    page.get_by_label("Uplink open for (s)").fill("120")
    uplink = page.get_by_role("img", name=re.compile("^Uplink open:"))
    expect(uplink).to_have_attribute(
        "aria-label", "Uplink open: 0 s to 2 min, 10 min to 12 min, 20 min to 22 min"
    )
    expect(uplink.locator(".span")).to_have_count(3)
    expect(page.get_by_role("img", name=re.compile("^Downlink open:"))).to_have_attribute(
        "aria-label", re.compile("0 s to 30 min")
    )
    page.get_by_label(drivers["name"], exact=True).check()
    page.get_by_text("More link settings").click()
    page.get_by_label(f"{watchers['name']} observes").check()
    keep_shot(page, "teacher-mission-form")
    page.get_by_role("button", name="Create mission").click()
    expect(page.get_by_role("status").filter(has_text="Mission created.")).to_be_visible()
    stored = next(
        m for m in teacher_api.get("/api/missions?limit=500").json()["items"] if m["title"] == title
    )
    assert stored["uplink_delay_s"] == stored["downlink_delay_s"] == today_s
    assert stored["class_ids"] == [drivers["id"]]
    assert stored["observer_class_ids"] == [watchers["id"]]

    # edit: the form shows what is stored, and saves a change
    page.get_by_role("link", name=f"Edit {title}").click()
    expect(page.get_by_role("heading", name="Edit mission")).to_be_visible()
    expect(page.get_by_label("Title", exact=True)).to_have_value(title)
    expect(page.get_by_label("Delay preset")).to_have_value("mars-today")
    expect(page.get_by_label("Uplink open for (s)")).to_have_value("120")
    page.get_by_label("Delay preset").select_option(label="Moon (1.3 s)")
    page.get_by_role("button", name="Save mission").click()
    expect(page.get_by_role("status").filter(has_text="Mission saved.")).to_be_visible()
    edited = teacher_api.get(f"/api/missions/{stored['id']}").json()
    assert (edited["uplink_delay_s"], edited["downlink_delay_s"]) == (1.3, 1.3)
    assert edited["windows"]["up"] == {"period_s": 600, "open_s": 120, "offset_s": 0}
    assert edited["observer_class_ids"] == [watchers["id"]]

    # duplicate: a copy opens for editing
    page.get_by_role("button", name=f"Duplicate {title}").click()
    expect(page.get_by_role("heading", name="Edit mission")).to_be_visible()
    expect(page.get_by_label("Title", exact=True)).to_have_value(f"{title} (copy)")
    copies = [
        m
        for m in teacher_api.get("/api/missions?limit=500").json()["items"]
        if m["title"] == f"{title} (copy)"
    ]
    assert len(copies) == 1 and copies[0]["uplink_delay_s"] == 1.3


def test_observer_classes_of_other_schools_are_found_and_kept_by_name(
    open_page: Callable[..., Page],
    teacher_state: Path,
    teacher_api: httpx.Client,
    admin_api: httpx.Client,
    server: LiveServer,
    unique: Callable[[str], str],
) -> None:
    school = admin_api.post("/api/schools", json={"name": unique("Hill School")}).json()
    other = (unique("hill-teacher"), "hill-teacher-pass-1")
    made = admin_api.post(
        "/api/users",
        json={"username": other[0], "password": other[1], "role": "teacher",
              "school_id": school["id"]},
    )  # fmt: skip
    assert made.status_code == 201, made.text
    watchers = server.api(*other).post("/api/classes", json={"name": unique("Year 8")}).json()
    drivers = teacher_api.post("/api/classes", json={"name": unique("Drivers")}).json()
    yard_id = next(
        y["id"] for y in teacher_api.get("/api/yards").json()["items"] if y["name"] == "mini"
    )
    rover = teacher_api.post(
        "/api/rovers", json={"name": unique("rover"), "yard_id": yard_id}
    ).json()
    title = unique("Watched by the Hill")

    page = open_page(teacher_state)
    page.goto("/#/missions/new")
    page.get_by_label("Title", exact=True).fill(title)
    page.get_by_label("Yard", exact=True).select_option(label="Mini Mars Yard (virtual)")
    page.get_by_label("Rover", exact=True).select_option(label=rover["name"])
    page.get_by_label(drivers["name"], exact=True).check()
    page.get_by_text("More link settings").click()
    # found by its school's name, shown with it; Enter searches, it does not send the form
    page.get_by_label("Class or school name").fill(school["name"])
    page.get_by_label("Class or school name").press("Enter")
    found = page.get_by_role("list", name="Classes found")
    label = f"{watchers['name']} ({school['name']})"
    expect(found).to_contain_text(label)
    page.get_by_role("button", name=f"Add {label}").click()
    expect(page.get_by_role("list", name="Observer classes of other schools")).to_contain_text(
        label
    )
    page.get_by_role("button", name="Create mission").click()
    expect(page.get_by_role("status").filter(has_text="Mission created.")).to_be_visible()
    stored = next(
        m for m in teacher_api.get("/api/missions?limit=500").json()["items"] if m["title"] == title
    )
    assert stored["observer_class_ids"] == [watchers["id"]]

    # the edit form names it again (no id anywhere), and removing it is saved
    page.get_by_role("link", name=f"Edit {title}").click()
    page.get_by_text("More link settings").click()
    chosen = page.get_by_role("list", name="Observer classes of other schools")
    expect(chosen).to_contain_text(label)
    page.get_by_role("button", name=f"Remove {label}").click()
    expect(chosen).to_contain_text("None chosen.")
    page.get_by_role("button", name="Save mission").click()
    expect(page.get_by_role("status").filter(has_text="Mission saved.")).to_be_visible()
    assert teacher_api.get(f"/api/missions/{stored['id']}").json()["observer_class_ids"] == []
    # only teachers and admins list other schools' classes
    assert server.api(*other).get("/api/classes/observable").status_code == 200
