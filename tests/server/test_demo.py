"""`marsyard demo` on the embedded default: it seeds, serves, prints working logins, and a
second start reuses what the first made."""

from __future__ import annotations

import asyncio
import contextlib
import json
import re
import subprocess
import sys
import time
from pathlib import Path

import httpx
import psutil
import pytest
import websockets

from tests.server.test_cli import _env
from tests.waiting import HANDSHAKE_S

ROVERS = ("mini-1", "main-1", "mini-cam", "main-cam")
WATCHED = (
    "/camera/front/image/compressed",
    "/camera/north_east/image/compressed",
    "/localization/pose",
    "/odom",
)
LOGIN_LINE = re.compile(r"^\s+(\w+)\s+(\S+)\s+password (\S+)$")
URL_LINE = re.compile(r"open (http://127\.0\.0\.1:\d+)/")


def _start_demo(data_dir: Path) -> tuple[subprocess.Popen[str], str, dict[str, str]]:
    process = subprocess.Popen(
        [sys.executable, "-m", "server.cli", "demo", "--port", "0"],
        env=_env(data_dir),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    assert process.stdout is not None
    url, logins = "", {}
    deadline = time.monotonic() + 90
    for line in process.stdout:
        if match := URL_LINE.search(line):
            url = match.group(1)
        if match := LOGIN_LINE.match(line.rstrip("\n")):
            logins[match.group(2)] = match.group(3)
        if "api/docs" in line or time.monotonic() > deadline:
            break
    if not url:
        process.kill()
        raise AssertionError(
            f"demo did not start: {process.stderr.read() if process.stderr else ''}"
        )
    return process, url, logins


async def _topics_seen(url: str, topics: tuple[str, ...], within: float) -> set[str]:
    seen: set[str] = set()
    async with websockets.connect(
        url, compression=None, max_size=2**22, open_timeout=HANDSHAKE_S
    ) as socket:
        for topic in topics:
            await socket.send(json.dumps({"op": "subscribe", "topic": topic}))
        deadline = time.monotonic() + within
        while seen != set(topics) and time.monotonic() < deadline:
            with contextlib.suppress(TimeoutError):
                frame = json.loads(await asyncio.wait_for(socket.recv(), 1.0))
                if frame.get("op") == "publish":
                    seen.add(frame["topic"])
    return seen


def _stop(process: subprocess.Popen[str]) -> None:
    process.terminate()
    try:
        process.wait(timeout=60)
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait()


def _token(url: str, username: str, password: str) -> dict[str, str]:
    reply = httpx.post(f"{url}/api/auth/token", data={"username": username, "password": password})
    assert reply.status_code == 200, (username, reply.text)
    return {"Authorization": f"Bearer {reply.json()['access_token']}"}


@pytest.mark.slow
def test_demo_seeds_a_school_whose_logins_work(tmp_path: Path) -> None:
    process, url, logins = _start_demo(tmp_path)
    try:
        assert {"admin", "teacher", "student1", "student2", "student3", "observer"} <= set(logins)
        student = _token(url, "student1", logins["student1"])
        missions = httpx.get(f"{url}/api/missions", headers=student).json()["items"]
        kinds = {m["kind"] for m in missions}
        assert kinds == {"teleop", "script", "teamsim"}
        delays = sorted(m["uplink_delay_s"] for m in missions)
        assert delays[0] == 0 and 5 in delays and 1200 in delays
        assert any(m["windows"] for m in missions)
        # the curriculum's ten missions, each with its objectives
        templated = [m for m in missions if m["template"]]
        assert len(templated) == 10 and all(m["objectives"] for m in templated)
        yards = httpx.get(f"{url}/api/yards", headers=student).json()["items"]
        assert {"mini", "main"} <= {y["name"] for y in yards}
        observer = _token(url, "observer", logins["observer"])
        seen = httpx.get(f"{url}/api/missions", headers=observer).json()["items"]
        assert len(seen) == len(missions)
        page = httpx.get(f"{url}/")
        assert page.status_code == 200 and "<html" in page.text.lower()
        # the simulated rovers are real daemons that connect over loopback with their tokens
        teacher = _token(url, "teacher", logins["teacher"])
        deadline = time.monotonic() + 120
        while True:
            rovers = httpx.get(f"{url}/api/rovers", headers=teacher).json()["items"]
            if all(r["last_seen_at"] for r in rovers) or time.monotonic() > deadline:
                break
            time.sleep(0.5)
        assert {r["name"] for r in rovers if r["last_seen_at"]} == set(ROVERS)
        daemons = psutil.Process(process.pid).children(recursive=True)
        assert len(daemons) == 4
        # a student's run sees the rover's camera, its localizer and the yard's fixed camera
        first_drive = next(m for m in missions if m["title"].startswith("First drive"))
        started = httpx.post(f"{url}/api/missions/{first_drive['id']}/runs", headers=student)
        assert started.status_code == 201, started.text
        token = student["Authorization"].split()[1]
        ws_url = url.replace("http://", "ws://") + started.json()["ws_path"] + f"?token={token}"
        seen = asyncio.run(_topics_seen(ws_url, WATCHED, within=90))
        assert seen == set(WATCHED), f"nothing on {set(WATCHED) - seen}"
    finally:
        _stop(process)
    # stopping the demo stops its rovers too
    _gone, alive = psutil.wait_procs(daemons, timeout=60)
    assert alive == []

    again, url2, logins2 = _start_demo(tmp_path)
    try:
        assert logins2 == logins
        teacher = _token(url2, "teacher", logins2["teacher"])
        missions2 = httpx.get(f"{url2}/api/missions", headers=teacher).json()["items"]
        assert len(missions2) == len(missions)
        rovers = httpx.get(f"{url2}/api/rovers", headers=teacher).json()["items"]
        assert sorted(r["name"] for r in rovers) == sorted(ROVERS)
    finally:
        _stop(again)
