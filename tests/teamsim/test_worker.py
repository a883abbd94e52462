"""The worker as a subprocess: JSON lines in and out."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any


def start(config: Path, speed: str) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-m", "teamsim.worker", "--case", "1", "--seed", "3",
         "--speed", speed, "--interval", "10", "--config", str(config)],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )  # fmt: skip


def read_until(proc: subprocess.Popen[str], op: str) -> list[dict[str, Any]]:
    assert proc.stdout is not None
    seen = []
    for line in proc.stdout:
        msg = json.loads(line)
        seen.append(msg)
        if msg["op"] == op:
            return seen
    raise AssertionError(f"no {op!r} line; stderr: {proc.stderr.read() if proc.stderr else ''}")


def send(proc: subprocess.Popen[str], text: str) -> None:
    assert proc.stdin is not None
    proc.stdin.write(text + "\n")
    proc.stdin.flush()


def test_worker_answers_bad_lines_accepts_commands_and_stops(tiny_file: Path) -> None:
    proc = start(tiny_file, "20")
    try:
        hello = read_until(proc, "hello")[-1]
        assert hello["case"] == "1" and hello["seed"] == 3
        snap = read_until(proc, "snapshot")[-1]["data"]
        assert {a["name"] for a in snap["agents"]} == {"base", "ugv1"}
        send(proc, "this is not json")
        assert "not JSON" in read_until(proc, "error")[-1]["error"]
        send(proc, json.dumps({"op": "command", "kind": "fly"}))
        assert "kind" in read_until(proc, "error")[-1]["error"]
        send(proc, json.dumps({"op": "command", "kind": "recall", "priority": "high"}))
        assert "priority" in read_until(proc, "error")[-1]["error"]
        send(proc, json.dumps({"op": "jump"}))
        assert "op" in read_until(proc, "error")[-1]["error"]
        send(proc, json.dumps({"op": "command", "kind": "recall", "priority": 95, "agent": "ugv1"}))
        ack = read_until(proc, "ack")[-1]
        assert ack["kind"] == "recall" and len(ack["ids"]) == 1
        send(proc, json.dumps({"op": "snapshot"}))
        snap = read_until(proc, "snapshot")[-1]["data"]
        assert any(c["id"] == ack["ids"][0] for c in snap["base_pool"])
        send(proc, json.dumps({"op": "stop"}))
        assert read_until(proc, "stopped")[-1]["time_s"] >= 0
        assert proc.wait(timeout=30) == 0
    finally:
        proc.kill()
        proc.communicate()


def test_worker_runs_a_mission_to_its_end(tiny_file: Path) -> None:
    proc = start(tiny_file, "0")
    try:
        lines = read_until(proc, "done")
        done = lines[-1]["result"]
        assert done["end_reason"] == "3D map complete"
        assert all(v is not None for v in done["metrics"].values())
        times = [m["data"]["time_s"] for m in lines if m["op"] == "snapshot"]
        assert times == sorted(times) and len(times) >= 3
        assert proc.wait(timeout=30) == 0
    finally:
        proc.kill()
        proc.communicate()
