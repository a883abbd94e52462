"""Benchmark of the link, each figure beside its target, in one run (`--json`: one object).

1. a bare relay written with the websockets library (the limit to compare against);
2. through the hub (`marsyard serve` in a subprocess, per-message deflate off):
   telemetry relay at zero delay rover -> one viewer (throughput, latency at 1,000 msg/s),
   durable commands accepted per second (each acknowledged only after its commit),
   delay-line timing at 5 s delay and 1,000 msg/s, for durable commands up and for telemetry
   down (`--quick`: 10 s instead of 60 s),
   fan-out of 10 frames/s of 30 KB to 50 viewers with one stalled, 1,000 idle viewers,
   and the same camera to 50 viewers with JSON beside 50 with `cbor-raw` (Foxglove's form),
   the server's CPU for each.

Run: `.venv/bin/python bench/link.py [--quick] [--json]`. Timings are noisy on a shared
machine; the bare relay is measured in the same run so the ratio is fair.
"""

from __future__ import annotations

import argparse
import asyncio
import base64
import contextlib
import json
import os
import re
import subprocess
import sys
import tempfile
import textwrap
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import orjson
import psutil
import websockets

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

PORT_RE = re.compile(r"running on \S+:(\d+)")
PAD = "x" * 120  # ~200-byte frames
TWIST = {"linear": {"x": 0.1, "y": 0.0, "z": 0.0}, "angular": {"x": 0.0, "y": 0.0, "z": 0.0}}

BARE_RELAY = textwrap.dedent(
    """
    import asyncio, sys
    import websockets
    viewers = set()
    async def handler(ws):
        if ws.request.path == "/v":
            viewers.add(ws)
            try:
                await ws.wait_closed()
            finally:
                viewers.discard(ws)
        else:
            async for message in ws:
                websockets.broadcast(viewers, message)
    async def main():
        async with websockets.serve(handler, "127.0.0.1", 0, compression=None) as server:
            port = server.sockets[0].getsockname()[1]
            print(f"running on 127.0.0.1:{port}", file=sys.stderr, flush=True)
            await asyncio.Future()
    try:
        import uvloop
        uvloop.install()
    except ImportError:
        pass
    asyncio.run(main())
    """
)


class Proc:
    """A server subprocess; the port read from its log."""

    def __init__(self, argv: list[str], env: dict[str, str] | None = None) -> None:
        self.proc = subprocess.Popen(
            argv, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True
        )
        self.port: int | None = None
        self.log: list[str] = []
        self._found = threading.Event()
        threading.Thread(target=self._drain, daemon=True).start()
        self.ps = psutil.Process(self.proc.pid)

    def _drain(self) -> None:
        assert self.proc.stderr is not None
        for line in self.proc.stderr:
            self.log.append(line)
            match = PORT_RE.search(line)
            if match and self.port is None:
                self.port = int(match.group(1))
                self._found.set()

    def wait_port(self) -> int:
        if not self._found.wait(90) or self.port is None:
            raise SystemExit("server did not start:\n" + "".join(self.log[-20:]))
        return self.port

    def rss(self) -> int:
        return int(self.ps.memory_info().rss)

    def cpu(self) -> float:
        times = self.ps.cpu_times()
        return float(times.user + times.system)

    def stop(self) -> None:
        self.proc.terminate()
        try:
            self.proc.wait(10)
        except subprocess.TimeoutExpired:
            self.proc.kill()


async def connect(url: str, **kwargs: Any) -> websockets.ClientConnection:
    kwargs.setdefault("max_size", None)
    return await websockets.connect(url, compression=None, open_timeout=60, **kwargs)


def pct(values: list[float], q: float) -> float:
    if not values:
        return float("nan")
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(q * len(ordered)))]


# --- relay measurements (the same for the bare relay and the hub) -------------------------


@dataclass
class Relay:
    send_url: str
    recv_url: str
    publish: Callable[[int, float], str]  # (n, t) -> frame
    subscribe: str | None = None  # a frame the viewer sends first


async def _viewer(relay: Relay) -> websockets.ClientConnection:
    viewer = await connect(relay.recv_url)
    if relay.subscribe:
        await viewer.send(relay.subscribe)
    return viewer


async def throughput(relay: Relay, count: int) -> tuple[float, int]:
    viewer = await _viewer(relay)
    sender = await connect(relay.send_url)
    await asyncio.sleep(0.5)
    got = 0
    done = asyncio.Event()

    async def receive() -> None:
        nonlocal got
        with contextlib.suppress(TimeoutError, websockets.ConnectionClosed):
            while got < count:
                await asyncio.wait_for(viewer.recv(), 5)
                got += 1
        done.set()

    task = asyncio.create_task(receive())
    started = time.perf_counter()
    for n in range(count):
        await sender.send(relay.publish(n, 0.0))
    await done.wait()
    elapsed = time.perf_counter() - started
    await task
    await sender.close()
    await viewer.close()
    return got / elapsed, count - got


async def latency(relay: Relay, rate: float, seconds: float) -> list[float]:
    viewer = await _viewer(relay)
    sender = await connect(relay.send_url)
    await asyncio.sleep(0.5)
    total = int(rate * seconds)
    lags: list[float] = []

    async def receive() -> None:
        with contextlib.suppress(TimeoutError, websockets.ConnectionClosed):
            while len(lags) < total:
                frame = orjson.loads(await asyncio.wait_for(viewer.recv(), 5))
                lags.append(time.perf_counter() - frame["msg"]["t"])

    task = asyncio.create_task(receive())
    start = time.perf_counter()
    for n in range(total):
        target = start + n / rate
        delay = target - time.perf_counter()
        if delay > 0:
            await asyncio.sleep(delay)
        await sender.send(relay.publish(n, time.perf_counter()))
    await task
    await sender.close()
    await viewer.close()
    return lags


def odom_frame(n: int, t: float) -> str:
    return orjson.dumps(
        {"op": "publish", "topic": "/odom", "msg": {"seq": n, "t": t, "pad": PAD}}
    ).decode()


# --- the hub's world -----------------------------------------------------------------------


async def build_world(data_dir: Path) -> dict[str, Any]:
    """One student with a zero-delay relay run, a 5 s timing run and a zero-delay durable run."""
    from worlds import seeding  # bench/worlds.py, beside this file

    world: dict[str, Any] = {}
    async with seeding(data_dir) as seed:
        student, world["token"] = await seed.student("bench-s")
        for name, up, down in [("relay", 0.0, 0.0), ("timing", 5.0, 5.0), ("durable", 0.0, 0.0)]:
            world[name] = await seed.run(name, student, up, down)
    return world


# --- hub-only measurements ---------------------------------------------------------------


async def durable_commands(base: str, world: dict[str, Any], count: int) -> float:
    run = world["durable"]["run"]
    student = await connect(f"{base}/ws/runs/{run}?token={world['token']}")
    await student.send('{"op":"set_level","level":"info"}')
    await asyncio.sleep(0.3)
    acks = 0

    async def receive() -> None:
        nonlocal acks
        while acks < count:
            frame = orjson.loads(await asyncio.wait_for(student.recv(), 30))
            if frame.get("msg") == "queued":
                acks += 1

    task = asyncio.create_task(receive())
    started = time.perf_counter()
    for n in range(count):
        await student.send(
            orjson.dumps(
                {"op": "publish", "id": f"d{n}", "topic": "/cmd_vel", "msg": TWIST}
            ).decode()
        )
    await task
    elapsed = time.perf_counter() - started
    await student.close()
    return count / elapsed


def lateness_report(lateness: list[float], *, sent: int, early: int) -> dict[str, Any]:
    """What a delay-line timing run reports: counts and lateness percentiles [ms]."""
    return {
        "received": len(lateness),
        "sent": sent,
        "early": early,
        "lateness_p50_ms": pct(lateness, 0.5) * 1e3,
        "lateness_p99_ms": pct(lateness, 0.99) * 1e3,
        "lateness_max_ms": max(lateness, default=float("nan")) * 1e3,
    }


async def _line_timing(
    sender: Any,
    receiver: Any,
    topic: str,
    message: Callable[[int, float], dict[str, Any]],
    sent_at: Callable[[dict[str, Any]], float],
    rate: float,
    seconds: float,
) -> dict[str, Any]:
    """Publishes `message(n, now)` on `topic` from `sender` at `rate` for `seconds`; reports
    how late each reached `receiver` against its 5 s delay (`sent_at` reads the send time)."""
    total = int(rate * seconds)
    lateness: list[float] = []
    early = 0

    async def receive() -> None:
        nonlocal early
        with contextlib.suppress(TimeoutError):
            while len(lateness) < total:
                frame = orjson.loads(await asyncio.wait_for(receiver.recv(), 10))
                now = time.time()
                due = sent_at(frame["msg"]) + 5.0
                early += now < due
                lateness.append(now - due)

    task = asyncio.create_task(receive())
    start = time.perf_counter()
    for n in range(total):
        delay = start + n / rate - time.perf_counter()
        if delay > 0:
            await asyncio.sleep(delay)
        frame = {"op": "publish", "topic": topic, "msg": message(n, time.time())}
        await sender.send(orjson.dumps(frame).decode())
    await task
    return lateness_report(lateness, sent=total, early=early)


async def delay_timing(
    base: str, world: dict[str, Any], rate: float, seconds: float
) -> dict[str, Any]:
    """Commands up a 5 s line (each committed before it is acknowledged)."""
    run, token = world["timing"]["run"], world["timing"]["rover_token"]
    rover = await connect(f"{base}/ws/rover?token={token}")
    await rover.send('{"op":"subscribe","topic":"/cmd_vel"}')
    student = await connect(f"{base}/ws/runs/{run}?token={world['token']}")
    await asyncio.sleep(0.5)
    report = await _line_timing(
        student,
        rover,
        "/cmd_vel",
        # the send time rides in linear.z, which the rover ignores
        lambda _n, now: {"linear": {"x": 0.1, "y": 0.0, "z": now}, "angular": TWIST["angular"]},
        lambda msg: float(msg["linear"]["z"]),
        rate,
        seconds,
    )
    await rover.close()
    await student.close()
    return report


async def telemetry_timing(
    base: str, world: dict[str, Any], rate: float, seconds: float
) -> dict[str, Any]:
    """The same line timing for telemetry down (no commit per message: the timer alone)."""
    run, token = world["timing"]["run"], world["timing"]["rover_token"]
    viewer = await connect(f"{base}/ws/runs/{run}?token={world['token']}")
    await viewer.send('{"op":"subscribe","topic":"/odom","queue_length":1000000}')
    rover = await connect(f"{base}/ws/rover?token={token}")
    await asyncio.sleep(0.5)
    report = await _line_timing(
        rover,
        viewer,
        "/odom",
        lambda n, now: {"seq": n, "t": now},
        lambda msg: float(msg["t"]),
        rate,
        seconds,
    )
    await rover.close()
    await viewer.close()
    return report


async def fan_out(base: str, world: dict[str, Any], server: Proc, seconds: float) -> dict[str, Any]:
    run, token = world["relay"]["run"], world["relay"]["rover_token"]
    topic = "/camera/front/image/compressed"
    subscribe = orjson.dumps({"op": "subscribe", "topic": topic}).decode()
    url = f"{base}/ws/runs/{run}?token={world['token']}"
    healthy = [await connect(url) for _ in range(49)]
    for viewer in healthy:
        await viewer.send(subscribe)
    stalled = await connect(url, max_queue=1)  # reads nothing: TCP backpressure
    await stalled.send(subscribe)
    rover = await connect(f"{base}/ws/rover?token={token}")
    await asyncio.sleep(1.0)
    data = base64.b64encode(os.urandom(22_500)).decode()  # 30 KB of base64
    frames = int(10 * seconds)
    counts = [0] * len(healthy)

    async def count(index: int, viewer: websockets.ClientConnection) -> None:
        with contextlib.suppress(TimeoutError):
            while counts[index] < frames:
                await asyncio.wait_for(viewer.recv(), 5)
                counts[index] += 1

    tasks = [asyncio.create_task(count(i, v)) for i, v in enumerate(healthy)]
    rss_before, cpu_before, wall_before = server.rss(), server.cpu(), time.perf_counter()
    rss_peak = rss_before
    start = time.perf_counter()
    for n in range(frames):
        delay = start + n / 10 - time.perf_counter()
        if delay > 0:
            await asyncio.sleep(delay)
        frame = {"op": "publish", "topic": topic, "msg": {"format": "jpeg", "data": data, "n": n}}
        await rover.send(orjson.dumps(frame).decode())
        rss_peak = max(rss_peak, server.rss())
    await asyncio.gather(*tasks)
    cpu = (server.cpu() - cpu_before) / (time.perf_counter() - wall_before)
    rss_after = server.rss()
    for viewer in [*healthy, rover]:
        await viewer.close()
    stalled.transport.abort()
    return {
        "frames": frames,
        "healthy_min_received": min(counts),
        "healthy_lost": sum(frames - c for c in counts),
        "server_cpu_percent": cpu * 100,
        "server_rss_growth_mb": (rss_after - rss_before) / 2**20,
        "server_rss_peak_growth_mb": (rss_peak - rss_before) / 2**20,
        "stream_mb_per_viewer": frames * len(data) / 2**20,
    }


async def camera_cpu(
    base: str, world: dict[str, Any], server: Proc, compression: str, seconds: float
) -> dict[str, Any]:
    """50 viewers of a 10 frames/s, 30 KB camera in one form: the server's CPU meanwhile."""
    run, token = world["relay"]["run"], world["relay"]["rover_token"]
    topic = "/camera/front/image/compressed"
    subscribe = {"op": "subscribe", "topic": topic, "compression": compression}
    url = f"{base}/ws/runs/{run}?token={world['token']}"
    viewers = [await connect(url) for _ in range(50)]
    for viewer in viewers:
        await viewer.send(orjson.dumps(subscribe).decode())
    rover = await connect(f"{base}/ws/rover?token={token}")
    await asyncio.sleep(1.0)
    data = base64.b64encode(os.urandom(22_500)).decode()  # 30 KB of base64
    frames = int(10 * seconds)
    counts = [0] * len(viewers)
    wrong_kind = [0]

    async def count(index: int, viewer: websockets.ClientConnection) -> None:
        with contextlib.suppress(TimeoutError):
            while counts[index] < frames:
                frame = await asyncio.wait_for(viewer.recv(), 5)
                wrong_kind[0] += isinstance(frame, str) != (compression == "none")
                counts[index] += 1

    tasks = [asyncio.create_task(count(i, v)) for i, v in enumerate(viewers)]
    cpu_before, wall_before = server.cpu(), time.perf_counter()
    for n in range(frames):
        delay = wall_before + n / 10 - time.perf_counter()
        if delay > 0:
            await asyncio.sleep(delay)
        header = {"seq": n, "stamp": {"secs": int(time.time()), "nsecs": 0}, "frame_id": "front"}
        msg = {"header": header, "format": "jpeg", "data": data}
        await rover.send(orjson.dumps({"op": "publish", "topic": topic, "msg": msg}).decode())
    await asyncio.gather(*tasks)
    cpu = (server.cpu() - cpu_before) / (time.perf_counter() - wall_before)
    for viewer in [*viewers, rover]:
        await viewer.close()
    await asyncio.sleep(0.5)
    return {
        "frames": frames,
        "lost": sum(frames - c for c in counts),
        "wrong_kind": wrong_kind[0],
        "server_cpu_percent": cpu * 100,
    }


async def idle_viewers(
    base: str, world: dict[str, Any], server: Proc, count: int
) -> dict[str, Any]:
    run = world["relay"]["run"]
    url = f"{base}/ws/runs/{run}?token={world['token']}"
    warm = await asyncio.gather(*(connect(url) for _ in range(20)))  # one-time costs first
    await asyncio.gather(*(v.close() for v in warm))
    await asyncio.sleep(0.5)
    before = server.rss()
    viewers = []
    for start in range(0, count, 50):
        viewers.extend(await asyncio.gather(*(connect(url) for _ in range(min(50, count - start)))))
    await asyncio.sleep(2.0)
    after = server.rss()
    await asyncio.gather(*(v.close() for v in viewers))
    return {
        "viewers": count,
        "kib_per_connection": (after - before) / count / 1024,
        "process_mb": after / 2**20,
    }


# --- the run -------------------------------------------------------------------------------


async def main(quick: bool) -> dict[str, Any]:
    results: dict[str, Any] = {"quick": quick}
    bare = Proc([sys.executable, "-c", BARE_RELAY])
    try:
        port = await asyncio.to_thread(bare.wait_port)
        relay = Relay(f"ws://127.0.0.1:{port}/r", f"ws://127.0.0.1:{port}/v", odom_frame)
        rate, lost = await throughput(relay, 20_000 if quick else 50_000)
        lags = await latency(relay, 1000, 3 if quick else 5)
        results["bare"] = {
            "msg_per_s": rate,
            "lost": lost,
            "p50_ms": pct(lags, 0.5) * 1e3,
            "p99_ms": pct(lags, 0.99) * 1e3,
        }
    finally:
        bare.stop()

    with tempfile.TemporaryDirectory(prefix="marsyard-bench-") as tmp:
        data_dir = Path(tmp)
        world = await build_world(data_dir)
        env = {
            **os.environ,
            "MARSYARD_ENVIRONMENT": "test",
            "MARSYARD_DATA_DIR": str(data_dir),
            "MARSYARD_LINK_COMMANDS_PER_S": "1000000",
            "MARSYARD_LINK_COMMAND_BURST": "1000000",
            "MARSYARD_LINK_RELIABLE_QUEUE": "1000000",
            # throughput is measured here, the limits in bench/abuse.py: lift them all
            **{
                f"MARSYARD_LINK_{name}": "1000000"
                for name in (
                    "USER_COMMANDS_PER_S",
                    "USER_COMMAND_BURST",
                    "RUN_COMMANDS_PER_S",
                    "RUN_COMMAND_BURST",
                    "ROVER_FRAMES_PER_S",
                    "ROVER_FRAME_BURST",
                    "ROVER_EVENTS_PER_S",
                    "ROVER_EVENT_BURST",
                    "VIEWER_FRAMES_PER_S",
                    "VIEWER_FRAME_BURST",
                )
            },
            "MARSYARD_LINK_USER_BYTES_IN_FLIGHT": str(1 << 30),
            "MARSYARD_LINK_RUN_BYTES_IN_FLIGHT": str(1 << 30),
            "MARSYARD_LINK_OUTBOX_MAX_BYTES": str(1 << 30),
            "MARSYARD_LINK_USER_SOCKETS": "10000",
            "MARSYARD_LINK_RUN_SOCKETS": "10000",
            "MARSYARD_LINK_FLOOD_BAN_S": "0",
            "MARSYARD_LINK_RUN_TELEMETRY_BYTES_IN_FLIGHT": str(1 << 30),
        }
        hub = Proc([sys.executable, "-m", "server.cli", "serve", "--port", "0"], env=env)
        try:
            port = await asyncio.to_thread(hub.wait_port)
            base = f"ws://127.0.0.1:{port}"
            # first, on a fresh process: later tests leave freed memory the viewers would reuse
            results["idle"] = await idle_viewers(base, world, hub, 1000)
            r = world["relay"]
            relay = Relay(
                f"{base}/ws/rover?token={r['rover_token']}",
                f"{base}/ws/runs/{r['run']}?token={world['token']}",
                odom_frame,
                subscribe='{"op":"subscribe","topic":"/odom","queue_length":1000000}',
            )
            rate, lost = await throughput(relay, 20_000 if quick else 50_000)
            lags = await latency(relay, 1000, 3 if quick else 5)
            results["hub_relay"] = {
                "msg_per_s": rate,
                "lost": lost,
                "fraction_of_bare": rate / results["bare"]["msg_per_s"],
                "p50_ms": pct(lags, 0.5) * 1e3,
                "p99_ms": pct(lags, 0.99) * 1e3,
                "added_p50_ms": (pct(lags, 0.5) * 1e3) - results["bare"]["p50_ms"],
                "added_p99_ms": (pct(lags, 0.99) * 1e3) - results["bare"]["p99_ms"],
            }
            results["durable_commands_per_s"] = await durable_commands(base, world, 5000)
            results["delay_timing"] = await delay_timing(base, world, 1000, 10 if quick else 60)
            results["telemetry_timing"] = await telemetry_timing(
                base, world, 1000, 10 if quick else 60
            )
            results["fan_out"] = await fan_out(base, world, hub, 5 if quick else 10)
            seconds = 5 if quick else 10
            forms = {form: await camera_cpu(base, world, hub, form, seconds)
                     for form in ("none", "cbor-raw")}  # fmt: skip
            forms["cbor_raw_over_json"] = (
                forms["cbor-raw"]["server_cpu_percent"] / forms["none"]["server_cpu_percent"]
            )
            results["camera_forms"] = forms
        finally:
            hub.stop()
    return results


def report(results: dict[str, Any]) -> None:
    bare, relay = results["bare"], results["hub_relay"]
    timing, fan, idle = results["delay_timing"], results["fan_out"], results["idle"]
    forms = results["camera_forms"]
    lat = f"p50 {relay['p50_ms']:.2f} ms, p99 {relay['p99_ms']:.2f} ms"
    added = f"p50 {relay['added_p50_ms']:.2f} ms, p99 {relay['added_p99_ms']:.2f} ms"
    late = (
        f"p50 {timing['lateness_p50_ms']:.1f} ms, p99 {timing['lateness_p99_ms']:.1f} ms, "
        f"max {timing['lateness_max_ms']:.1f} ms"
    )
    tele = results["telemetry_timing"]
    tele_late = (
        f"p50 {tele['lateness_p50_ms']:.1f} ms, p99 {tele['lateness_p99_ms']:.1f} ms, "
        f"max {tele['lateness_max_ms']:.1f} ms"
    )
    rss = (
        f"+{fan['server_rss_growth_mb']:.1f} MB (peak +{fan['server_rss_peak_growth_mb']:.1f})"
        f" vs {fan['stream_mb_per_viewer']:.1f} MB streamed"
    )
    rows: list[tuple[str, str, str]] = [
        ("bare websockets relay", f"{bare['msg_per_s']:,.0f} msg/s", "(the limit; ~86,000 here)"),
        (
            "bare relay latency @1k/s",
            f"p50 {bare['p50_ms']:.2f} ms, p99 {bare['p99_ms']:.2f} ms",
            "(~0.45 ms p99)",
        ),
        ("hub telemetry relay", f"{relay['msg_per_s']:,.0f} msg/s", ">= 10,000 msg/s"),
        ("  fraction of bare relay", f"{relay['fraction_of_bare']:.0%}", ">= 25%"),
        ("  lost", f"{relay['lost']}", "0"),
        ("hub latency @1k/s", lat, ""),
        ("  added over bare", added, "p50 <= 1 ms, p99 <= 5 ms"),
        (
            "durable commands accepted",
            f"{results['durable_commands_per_s']:,.0f} /s",
            ">= 1,000 /s",
        ),
        (
            "command line 5 s @1k/s",
            f"{timing['received']}/{timing['sent']} received, {timing['early']} early",
            "none early",
        ),
        ("  lateness", late, "p99 <= 10 ms, max <= 50 ms"),
        (
            "telemetry line 5 s @1k/s",
            f"{tele['received']}/{tele['sent']} received, {tele['early']} early",
            "none early",
        ),
        ("  lateness", tele_late, "p99 <= 10 ms, max <= 50 ms"),
        (
            "fan-out 50 x 10 fps x 30 KB",
            f"healthy lost {fan['healthy_lost']} of {fan['frames']} each",
            "0 lost",
        ),
        ("  stalled viewer: server RSS", rss, "bounded"),
        ("  server CPU", f"{fan['server_cpu_percent']:.1f}% of a core", "reported"),
        (
            "camera 50 JSON viewers",
            f"{forms['none']['server_cpu_percent']:.1f}% of a core, lost {forms['none']['lost']}",
            "reported (the peer of the row below)",
        ),
        (
            "camera 50 cbor-raw viewers",
            f"{forms['cbor-raw']['server_cpu_percent']:.1f}% of a core, "
            f"lost {forms['cbor-raw']['lost']}, {forms['cbor_raw_over_json']:.2f}x JSON",
            "<= 1.5x JSON (goal < 1x), 0 lost",
        ),
        (
            "1,000 idle viewers",
            f"{idle['kib_per_connection']:.1f} KiB each, process {idle['process_mb']:.0f} MB",
            "reported",
        ),
    ]
    width = max(len(r[0]) for r in rows)
    for name, value, target in rows:
        print(f"{name:<{width}}  {value:<48}  {target}")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="shorter runs (10 s timing)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args()
    figures = asyncio.run(main(args.quick))
    if args.json:
        print(json.dumps(figures))
    else:
        report(figures)
