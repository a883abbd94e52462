"""Helpers for the curriculum's end-to-end tests: a real server on a free port, a teacher who
instantiates a shipped template for the link world's class, the real rover daemon
(`python -m rover_agent.cli --backend sim`) and a student who sends scripts through the run's
delay lines and reads the verdicts."""

from __future__ import annotations

import asyncio
import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Awaitable, Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import httpx

from tests.server.link.conftest import World

REPO = Path(__file__).resolve().parents[3]
DONE_KINDS = frozenset({"script_done", "script_failed", "refused"})
# a loaded 2-core machine: the daemon may take long to start, a run long to finish
DEADLINE_S = 120.0
# the simulated body's seed (its wheel slip); the curriculum must pass on any, so a robustness
# run sets MARSYARD_TEST_ROVER_SEED to each of several (the recorded runs are in the commit)
ROVER_SEED = int(os.environ.get("MARSYARD_TEST_ROVER_SEED", "1"))


# how often a wait asks the server again: an attempt waits a few times (the recorder's first
# poses, each script's end, the verdicts), each time half a period on average, and a template's
# test makes two attempts; 0.2 s keeps that under a second a test at ~5 cheap reads a second
POLL_S = 0.2


async def until(
    probe: Callable[[], Awaitable[Any]], ok: Callable[[Any], bool], within_s: float = DEADLINE_S
) -> Any:
    """Calls `probe` until `ok(answer)` holds (then returns the answer) or the deadline passes
    (then returns the last answer, for the caller's assertion to show)."""
    deadline = time.monotonic() + within_s
    while True:
        answer = await probe()
        if ok(answer) or time.monotonic() > deadline:
            return answer
        await asyncio.sleep(POLL_S)


@dataclass
class Daemon:
    process: subprocess.Popen[bytes]
    log: Path

    def stop(self) -> None:
        self.process.send_signal(signal.SIGTERM)
        try:
            self.process.wait(timeout=15)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()

    def tail(self) -> str:
        return self.log.read_text(errors="replace")[-3000:]


def start_daemon(world: World, folder: Path, *, camera: bool, seed: int = ROVER_SEED) -> Daemon:
    """The simulated rover of the link world, its state and log in `folder`, its wheels
    slipping as `seed` draws. With `camera`, a small simulated camera (pictures and the
    localizer, as on the demo's rovers); without, only wheels (dead reckoning) and the truth."""
    token = folder / "rover.token"
    token.write_text(world.rover_token + "\n")
    config = folder / "rover.json"
    document: dict[str, Any] = {"yard": "mini", "backend": "sim", "max_speed_mps": 0.5}
    document["seed"] = seed
    if camera:
        document["camera"] = {"source": "sim", "fps": 5, "width": 320, "height": 240}
    config.write_text(json.dumps(document))
    argv = [sys.executable, "-m", "rover_agent.cli", "--server", world.http]
    argv += ["--rover", "link-rover", "--token-file", str(token), "--config", str(config)]
    argv += ["--state-file", str(folder / "rover.state.json")]
    log = folder / "daemon.log"
    with log.open("wb") as out:
        process = subprocess.Popen(argv, cwd=REPO, stdout=out, stderr=subprocess.STDOUT)
    return Daemon(process, log)


class Classroom:
    """The teacher and student of a served link world, over HTTP."""

    def __init__(self, world: World, http: httpx.AsyncClient) -> None:
        self.world, self.http = world, http

    async def call(self, method: str, path: str, who: Any, **kwargs: Any) -> Any:
        reply = await self.http.request(method, path, headers=who.headers, **kwargs)
        assert reply.status_code < 300, f"{method} {path}: {reply.status_code} {reply.text}"
        return reply.json() if reply.content else None

    async def instantiate(self, slug: str, **patch: Any) -> dict[str, Any]:
        """The teacher makes a mission of template `slug` for the class (then PATCHes it with
        `patch`, if any); the link world's own run is ended so the rover is free."""
        teacher = self.world.teacher
        own = await self.call("GET", f"/api/missions/{self.world.mission_id}", teacher)
        classes = await self.call("GET", "/api/classes", teacher)
        class_id = next(c["id"] for c in classes["items"] if c["name"] == "link-class")
        body = {
            "template": slug,
            "yard_id": own["yard_id"],
            "rover_id": self.world.rover_id,
            "class_ids": [class_id],
        }
        mission: dict[str, Any] = await self.call("POST", "/api/missions", teacher, json=body)
        if patch:
            mission = await self.call(
                "PATCH", f"/api/missions/{mission['id']}", teacher, json=patch
            )
        await self.call("POST", f"/api/runs/{self.world.run_id}/end", teacher)
        return mission

    async def objectives(self, run_id: int) -> dict[str, Any]:
        body: dict[str, Any] = await self.call(
            "GET", f"/api/runs/{run_id}/objectives", self.world.student
        )
        return body

    async def send_and_wait(self, run_id: int, text: str) -> dict[str, Any]:
        """The student sends a script; the run's record once the rover says it is over."""
        sent = await self.call(
            "POST", f"/api/runs/{run_id}/script", self.world.student, json={"text": text}
        )
        command_id = sent["message_id"]
        record: dict[str, Any] = await until(
            lambda: self.call("GET", f"/api/runs/{run_id}/record", self.world.teacher),
            lambda r: bool(finished(r, command_id)),
            within_s=DEADLINE_S * 2,
        )
        assert finished(record, command_id), f"{command_id} did not finish: {record['events']}"
        return record

    async def attempt(
        self, mission_id: int, scripts: list[str], wanted: Callable[[list[str]], bool]
    ) -> dict[str, Any]:
        """One attempt of the student: a new run, each script sent once the last one has
        finished on the rover, then the run ended; its verdicts once `wanted(statuses)` holds
        (the last poses reach the database a moment after the run's end)."""
        student = self.world.student
        run = await self.call("POST", f"/api/missions/{mission_id}/runs", student)
        run_id = run["id"]
        # the daemon is connected and the recorder keeps the run's true poses (the first write
        # may hold an /odom sample and not yet the truth published beside it)
        body = await until(lambda: self.objectives(run_id), lambda b: b["pose_source"] == "truth")
        assert body["pose_source"] == "truth", body
        for text in scripts:
            await self.send_and_wait(run_id, text)
        await self.call("POST", f"/api/runs/{run_id}/end", student)
        return await until(lambda: self.objectives(run_id), lambda b: wanted(statuses(b)))


def finished(record: dict[str, Any], command_id: str) -> list[dict[str, Any]]:
    """The events of `record` that say command `command_id` is over (done, failed, refused)."""
    return [
        e
        for e in record["events"]
        if e.get("command_id") == command_id and e.get("kind") in DONE_KINDS
    ]


def statuses(body: dict[str, Any]) -> list[str]:
    return [o["status"] for o in body["objectives"]]
