"""Benchmark of the rover daemon with its camera and localizer, each figure beside its target.

1. CPU of one `marsyard-rover --backend sim --camera sim` (640x480 at 10 frames/s, the
   localizer on), beside the same daemon with the localizer off, in one run (target <= 25% of
   one core here, so that a Raspberry Pi 4 carries it; goal <= 10%);
2. frame latency from the picture being taken to a viewer, through a zero-delay run
   (p99 <= 50 ms);
3. how many such rovers one machine carries at 10 frames/s: 2, 3, 4, ... at once, each with its
   own run and viewer, until one falls below 9.5 frames/s at its viewer.

Run: `.venv/bin/python bench/rover.py [--quick] [--json]`; the server is `marsyard serve` in a
subprocess, as in bench/link.py.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import psutil

sys.path.insert(0, str(Path(__file__).resolve().parent))
from link import Proc, connect, pct  # bench/link.py, beside this file
from worlds import seeding  # bench/worlds.py

FPS = 10


async def build_world(data_dir: Path, rovers: int) -> dict[str, Any]:
    """One student and one zero-delay run per rover (as many sockets as a class would hold;
    the server allows each person 8)."""
    world: dict[str, Any] = {"rovers": []}
    async with seeding(data_dir) as seed:
        for n in range(rovers):
            student, viewer_token = await seed.student(f"bench-s{n}")
            run = await seed.run(f"r{n}", student)
            world["rovers"].append(
                {"name": f"r{n}", "token": run["rover_token"], "run": run["run"],
                 "viewer_token": viewer_token}
            )  # fmt: skip
    return world


class Daemon:
    """One `marsyard-rover` subprocess with the sim camera."""

    def __init__(self, folder: Path, http: str, rover: dict[str, Any], localizer: bool) -> None:
        folder.mkdir(parents=True, exist_ok=True)
        (folder / "token").write_text(rover["token"])
        config = {"yard": "mini", "camera": {"source": "sim", "fps": FPS}}
        config["localizer"] = {"enabled": localizer}
        (folder / "rover.json").write_text(json.dumps(config))
        argv = [sys.executable, "-m", "rover_agent.cli", "--server", http, "--rover"]
        argv += [rover["name"], "--token-file", str(folder / "token"), "--backend", "sim"]
        argv += ["--config", str(folder / "rover.json"), "--log-level", "WARNING"]
        self.proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        self.ps = psutil.Process(self.proc.pid)

    def cpu(self) -> float:
        times = self.ps.cpu_times()
        return float(times.user + times.system)

    def stop(self) -> None:
        self.proc.terminate()
        try:
            self.proc.wait(10)
        except subprocess.TimeoutExpired:
            self.proc.kill()


class Viewer:
    """A student's socket on a run, counting camera frames and their latency."""

    def __init__(self) -> None:
        self.lags: list[float] = []
        self.frames = 0
        self.task: asyncio.Task[None] | None = None
        self.socket: Any = None

    async def start(self, url: str) -> None:
        socket = self.socket = await connect(url)
        topic = "/camera/front/image/compressed"
        await socket.send(json.dumps({"op": "subscribe", "topic": topic}))
        self.task = asyncio.create_task(self._read(socket))

    async def _read(self, socket: Any) -> None:
        with contextlib.suppress(Exception):
            async for text in socket:
                now = time.time()
                frame = json.loads(text)
                if frame.get("op") != "publish":
                    continue
                stamp = frame["msg"]["header"]["stamp"]
                self.lags.append(now - (stamp["secs"] + stamp["nsecs"] * 1e-9))
                self.frames += 1

    def reset(self) -> None:
        self.lags.clear()
        self.frames = 0

    async def stop(self) -> None:
        """Close the socket too: the server holds at most 8 per person."""
        if self.task is not None:
            self.task.cancel()
        if self.socket is not None:
            await self.socket.close()


async def measure(
    base: str, http: str, world: dict[str, Any], folder: Path, count: int, localizer: bool,
    seconds: float,
) -> dict[str, Any]:  # fmt: skip
    """`count` daemons at once, each watched by a viewer: CPU and frames over `seconds`."""
    rovers = world["rovers"][:count]
    viewers = [Viewer() for _ in rovers]
    for viewer, rover in zip(viewers, rovers, strict=True):
        await viewer.start(f"{base}/ws/runs/{rover['run']}?token={rover['viewer_token']}")
    daemons = [
        Daemon(folder / f"{rover['name']}-{count}-{localizer}", http, rover, localizer)
        for rover in rovers
    ]
    try:
        deadline = time.monotonic() + 60
        while min(v.frames for v in viewers) < FPS and time.monotonic() < deadline:  # noqa: ASYNC110
            await asyncio.sleep(0.2)  # started, connected, localizing
        await asyncio.sleep(2.0)
        for viewer in viewers:
            viewer.reset()
        cpu_before = [d.cpu() for d in daemons]
        started = time.monotonic()
        await asyncio.sleep(seconds)
        elapsed = time.monotonic() - started
        cpu = [(d.cpu() - c) / elapsed for d, c in zip(daemons, cpu_before, strict=True)]
        rates = [v.frames / elapsed for v in viewers]
        lags = [lag for v in viewers for lag in v.lags]
    finally:
        for daemon in daemons:
            daemon.stop()
        for viewer in viewers:
            await viewer.stop()
    return {
        "rovers": count,
        "cpu_percent_each": [c * 100 for c in cpu],
        "fps_each": rates,
        "min_fps": min(rates),
        "latency_p50_ms": pct(lags, 0.5) * 1e3,
        "latency_p99_ms": pct(lags, 0.99) * 1e3,
    }


async def main(quick: bool) -> dict[str, Any]:
    seconds = 8.0 if quick else 20.0
    most = 6 if quick else 10
    results: dict[str, Any] = {"quick": quick, "cores": os.cpu_count()}
    with tempfile.TemporaryDirectory(prefix="marsyard-bench-rover-") as tmp:
        data_dir = Path(tmp)
        world = await build_world(data_dir, most)
        env = {**os.environ, "MARSYARD_ENVIRONMENT": "test", "MARSYARD_DATA_DIR": str(data_dir)}
        server = Proc([sys.executable, "-m", "server.cli", "serve", "--port", "0"], env=env)
        try:
            port = await asyncio.to_thread(server.wait_port)
            base, http = f"ws://127.0.0.1:{port}", f"http://127.0.0.1:{port}"
            on = await measure(base, http, world, data_dir, 1, True, seconds)
            off = await measure(base, http, world, data_dir, 1, False, seconds)
            results["one_rover"] = {
                "cpu_percent": on["cpu_percent_each"][0],
                "cpu_percent_localizer_off": off["cpu_percent_each"][0],
                "fps": on["fps_each"][0],
                "latency_p50_ms": on["latency_p50_ms"],
                "latency_p99_ms": on["latency_p99_ms"],
            }
            ramp = []
            for count in range(2, most + 1):
                step = await measure(base, http, world, data_dir, count, True, seconds)
                ramp.append(step)
                if step["min_fps"] < FPS - 0.5:
                    break
            carried = [s["rovers"] for s in ramp if s["min_fps"] >= FPS - 0.5]
            results["ramp"] = ramp
            results["rovers_carried"] = max(carried, default=1)
            results["ramp_limit_reached"] = bool(ramp) and ramp[-1]["min_fps"] >= FPS - 0.5
        finally:
            server.stop()
    one = results["one_rover"]
    results["meets_targets"] = one["cpu_percent"] <= 25 and one["latency_p99_ms"] <= 50
    return results


def report(results: dict[str, Any]) -> None:
    one = results["one_rover"]
    carried = f"{results['rovers_carried']} at >= 9.5 frames/s each"
    if results["ramp_limit_reached"]:
        carried += " (the ramp's end: at least this many)"
    rows = [
        ("daemon CPU, camera 10 fps + localizer", f"{one['cpu_percent']:.1f}% of a core",
         "<= 25% (goal <= 10%)"),
        ("  the same, localizer off", f"{one['cpu_percent_localizer_off']:.1f}% of a core",
         "reported"),
        ("  frames at the viewer", f"{one['fps']:.1f} /s", f"{FPS} /s"),
        ("frame latency, taken to viewer, 0 delay",
         f"p50 {one['latency_p50_ms']:.1f} ms, p99 {one['latency_p99_ms']:.1f} ms", "p99 <= 50 ms"),
        (f"rovers carried by {results['cores']} cores", carried, "reported"),
    ]  # fmt: skip
    for step in results["ramp"]:
        cpu = sum(step["cpu_percent_each"]) / len(step["cpu_percent_each"])
        rows.append(
            (
                f"  {step['rovers']} rovers at once",
                f"min {step['min_fps']:.1f} frames/s, {cpu:.0f}% CPU each, "
                f"p99 {step['latency_p99_ms']:.0f} ms",
                "",
            )
        )
    width = max(len(r[0]) for r in rows)
    for name, value, target in rows:
        print(f"{name:<{width}}  {value:<52}  {target}")
    print(f"meets targets: {results['meets_targets']}")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="8 s per measurement")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args()
    figures = asyncio.run(main(args.quick))
    if args.json:
        print(json.dumps(figures))
    else:
        report(figures)
