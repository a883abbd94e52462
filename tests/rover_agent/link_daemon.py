"""`marsyard-rover` started against a served link (the `served` fixture), and the stamps and
poses read back: shared by the end-to-end tests of the simulated and the serial rover."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path
from typing import Any

from tests.server.link.conftest import World

REPO = Path(__file__).resolve().parents[2]


def start_link_daemon(world: World, tmp_path: Path, *backend: str) -> subprocess.Popen[bytes]:
    """`marsyard-rover` as the world's rover, with `backend` arguments; its output in
    daemon.log and its state file in `tmp_path`."""
    token = tmp_path / "rover.token"
    token.write_text(world.rover_token + "\n")
    argv = [sys.executable, "-m", "rover_agent.cli", "--server", world.http, "--rover"]
    argv += ["link-rover", "--token-file", str(token), *backend]
    argv += ["--state-file", str(tmp_path / "rover.state.json")]
    log = (tmp_path / "daemon.log").open("wb")
    return subprocess.Popen(argv, cwd=REPO, stdout=log, stderr=subprocess.STDOUT)


def stamped(message: dict[str, Any]) -> float:
    """A message's stamp on the rover's clock: its header's, or an event's own."""
    t = message["header"]["stamp"] if "header" in message else message["stamp"]
    return float(t["secs"]) + float(t["nsecs"]) * 1e-9


def position(frame: dict[str, Any]) -> tuple[float, float]:
    point = frame["msg"]["pose"]["pose"]["position"]
    return float(point["x"]), float(point["y"])
