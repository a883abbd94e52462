"""A mission in a process of its own, speaking JSON lines on stdin and stdout.

    python -m teamsim.worker --case 3 --seed 1 [--speed 10] [--interval 5] [--config F]

``--speed`` is simulated seconds per wall-clock second (0: as fast as possible);
``--interval`` is the simulated time between snapshots.

Out (stdout, one JSON object a line):

- ``{"op": "hello", "case": "3", "seed": 1, "speed": 10.0, "interval_s": 5.0}`` first;
- ``{"op": "snapshot", "data": {...}}`` every interval (``data`` is
  ``Simulation.snapshot()``: agents with pose, battery, storage and run-length encoded
  occupancy and imaging grids, link graphs per channel with rates, progress);
- ``{"op": "ack", "kind": ..., "ids": [...], "time_s": t}`` for each accepted command;
- ``{"op": "error", "error": "...", "line": "..."}`` for a line it cannot use (bad JSON,
  unknown op, bad field); the worker carries on;
- ``{"op": "done", "result": {...}}`` when the mission ends, then the worker exits 0;
  after ``stop`` it sends ``{"op": "stopped", "time_s": t}`` and exits 0.

In (stdin, one JSON object a line):

- ``{"op": "command", "kind": K, "priority": P, ...params}`` adds a command to the base's
  pool; K is recall (``agent`` optional: every agent), mule (``target``, ``agent``
  optional), explore, image, transfer (``agent``), goto (``agent``, ``x``, ``y`` [m]) or
  cancel (``command``); P is 0..100 (optional);
- ``{"op": "snapshot"}`` asks for a snapshot now;
- ``{"op": "stop"}`` ends the worker. End of input is read as stop.
"""

from __future__ import annotations

import argparse
import json
import queue
import sys
import threading
import time
from typing import Any, TextIO

from teamsim.config import ConfigError, load_config
from teamsim.simulation import Simulation

MAX_LINE = 65_536


def _emit(out: TextIO, obj: dict[str, Any]) -> None:
    out.write(json.dumps(obj) + "\n")
    out.flush()


def _reader(stream: TextIO, lines: queue.Queue[str | None]) -> None:
    for line in stream:
        lines.put(line)
    lines.put(None)


def handle(sim: Simulation, line: str, out: TextIO) -> bool:
    """Act on one input line; False means stop."""
    text = line.strip()
    if not text:
        return True
    if len(text) > MAX_LINE:
        _emit(
            out,
            {"op": "error", "error": f"line longer than {MAX_LINE} characters", "line": text[:200]},
        )
        return True
    try:
        msg = json.loads(text)
    except json.JSONDecodeError as exc:
        _emit(out, {"op": "error", "error": f"not JSON: {exc.msg}", "line": text[:200]})
        return True
    if not isinstance(msg, dict):
        _emit(out, {"op": "error", "error": "expected a JSON object", "line": text[:200]})
        return True
    op = msg.get("op")
    if op == "stop":
        return False
    if op == "snapshot":
        _emit(out, {"op": "snapshot", "data": sim.snapshot()})
        return True
    if op != "command":
        _emit(
            out,
            {
                "op": "error",
                "error": f"op: expected command, snapshot or stop, got {op!r}",
                "line": text[:200],
            },
        )
        return True
    params = {k: v for k, v in msg.items() if k not in ("op", "kind", "priority")}
    kind, priority = msg.get("kind"), msg.get("priority")
    if not isinstance(kind, str):
        _emit(out, {"op": "error", "error": "kind: missing or not a string", "line": text[:200]})
        return True
    if priority is not None and (isinstance(priority, bool) or not isinstance(priority, int)):
        _emit(
            out,
            {"op": "error", "error": "priority: expected an integer 0..100", "line": text[:200]},
        )
        return True
    try:
        ids = sim.add_base_command(kind, priority, **params)
    except (ValueError, TypeError) as exc:
        _emit(out, {"op": "error", "error": str(exc), "line": text[:200]})
        return True
    _emit(out, {"op": "ack", "kind": kind, "ids": ids, "time_s": sim.time_s})
    return True


def serve(sim: Simulation, speed: float, interval_s: float, inp: TextIO, out: TextIO) -> int:
    lines: queue.Queue[str | None] = queue.Queue()
    threading.Thread(target=_reader, args=(inp, lines), daemon=True).start()
    _emit(
        out,
        {
            "op": "hello",
            "case": sim.config.case,
            "seed": sim.seed,
            "speed": speed,
            "interval_s": interval_s,
        },
    )
    _emit(out, {"op": "snapshot", "data": sim.snapshot()})
    next_snap = sim.time_s + interval_s
    start_wall, start_sim = time.monotonic(), sim.time_s
    while True:
        while True:
            try:
                line = lines.get_nowait()
            except queue.Empty:
                break
            if line is None or not handle(sim, line, out):
                _emit(out, {"op": "stopped", "time_s": sim.time_s})
                return 0
        if sim.done:
            _emit(out, {"op": "snapshot", "data": sim.snapshot()})
            result = sim.result()
            small = {k: v for k, v in result.items() if k not in ("series", "links", "events")}
            _emit(out, {"op": "done", "result": small})
            return 0
        if speed > 0:
            ahead = (sim.time_s - start_sim) / speed - (time.monotonic() - start_wall)
            if ahead > 0:
                time.sleep(min(ahead, 0.05))
                continue
        sim.step()
        if sim.time_s >= next_snap:
            _emit(out, {"op": "snapshot", "data": sim.snapshot()})
            next_snap += interval_s


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m teamsim.worker")
    parser.add_argument("--case", default="3")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--speed", type=float, default=10.0)
    parser.add_argument("--interval", type=float, default=5.0)
    parser.add_argument("--config", help="JSON file merged over the defaults")
    args = parser.parse_args(argv)
    try:
        sim = Simulation(load_config(args.case, path=args.config), args.seed)
    except (ConfigError, OSError, json.JSONDecodeError) as exc:
        _emit(sys.stdout, {"op": "error", "error": str(exc), "line": ""})
        return 2
    return serve(sim, args.speed, args.interval, sys.stdin, sys.stdout)


if __name__ == "__main__":
    sys.exit(main())
