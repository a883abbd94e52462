"""Benchmark of the serial backend against the real firmware in simavr (`--json`: one object).

1. command round trip: a ping (`P`) written by the backend's link, through the pseudo-terminal
   and the emulated UART at 115200 baud, parsed and acknowledged by the firmware, the `A` read
   back; p50 and p99 over the run, while reports stream at the same time;
2. sensor reports: the firmware set to 50 Hz, reports received per second over the run and
   lines lost (gaps in the firmware's numbering) or refused.

The emulator is held to real time but cannot go faster than the machine lets it: its speed
(the chip's clock over the wall's) is printed too. Below 1.00 the wall-clock figures measure
the emulator, and the round trip scaled to the chip's clock estimates what a real Uno gives.

Needs gcc-avr, avr-libc and libsimavr-dev (.ci/run installs them). Run:
`.venv/bin/python bench/serial.py [--seconds S] [--json]`. The emulator is held to real time;
on a loaded machine it falls behind, which shows as a report rate below 50 Hz.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
# this file is named serial.py: its own folder must not shadow pyserial's `serial`
sys.path[0] = str(ROOT)

from rover_agent.backends.serial_link import SerialLink  # noqa: E402
from rover_agent.backends.serial_protocol import Report  # noqa: E402
from rover_agent.firmware.emulator import (  # noqa: E402
    EmulatedRover,
    build_firmware,
    simavr_missing,
)

RATE_HZ = 50


def percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(q * len(ordered)))]


async def measure(seconds: float) -> dict[str, float]:
    with tempfile.TemporaryDirectory() as folder:
        elf, harness = build_firmware(Path(folder))
        rover = EmulatedRover(elf, harness, Path(folder) / "ttyACM0")
        reports: list[tuple[float, Report]] = []

        def on_event(event: object) -> None:
            if isinstance(event, Report):
                reports.append((time.monotonic(), event))

        link = SerialLink(str(rover.link), on_event=on_event)
        try:
            await link.open()
            await link.request(link.protocol.report_rate(RATE_HZ))
            await asyncio.sleep(0.5)  # settle
            first = len(reports)
            counts_before = dict(link.protocol.counts)
            trips: list[float] = []
            start = time.monotonic()
            while time.monotonic() - start < seconds:
                sent = time.perf_counter()
                await link.request(link.protocol.ping(), answer_within_s=1.0)
                trips.append((time.perf_counter() - sent) * 1000.0)
                await asyncio.sleep(0.02)
            elapsed = time.monotonic() - start
            window = reports[first:]
            counts = link.protocol.counts
            lost = counts["lines_lost"] - counts_before.get("lines_lost", 0)
            refused = sum(
                n - counts_before.get(key, 0) for key, n in counts.items() if "refused" in key
            )
            firmware_s = ((window[-1][1].ms - window[0][1].ms) % 2**32) / 1000.0
            speed = firmware_s / (window[-1][0] - window[0][0])
        finally:
            await link.close()
            rover.close()
    return {
        "round_trip_p50_ms": percentile(trips, 0.50),
        "round_trip_p99_ms": percentile(trips, 0.99),
        "round_trips": len(trips),
        "emulator_speed": speed,
        "round_trip_p99_chip_ms": percentile(trips, 0.99) * speed,
        "reports_per_s_wall": len(window) / elapsed,
        "reports_per_s_firmware_clock": (len(window) - 1) / firmware_s if firmware_s else 0.0,
        "report_lines_lost": lost,
        "lines_refused": refused,
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args()
    missing = simavr_missing()
    if missing:
        print(f"bench/serial.py: cannot emulate the firmware here: {missing}", file=sys.stderr)
        return 1
    figures = asyncio.run(measure(args.seconds))
    if args.json:
        print(json.dumps(figures))
        return 0
    rows = [
        ("command round trip p50", f"{figures['round_trip_p50_ms']:.2f} ms", ""),
        ("command round trip p99", f"{figures['round_trip_p99_ms']:.2f} ms", "target < 20 ms"),
        ("round trips measured", f"{figures['round_trips']}", ""),
        ("emulator speed (chip clock / wall clock)", f"{figures['emulator_speed']:.2f}", "1.00"),
        (
            "round trip p99 on the chip's clock (estimate)",
            f"{figures['round_trip_p99_chip_ms']:.2f} ms",
            "target < 20 ms",
        ),
        ("sensor reports (wall clock)", f"{figures['reports_per_s_wall']:.1f} /s", "target 50"),
        (
            "sensor reports (firmware clock)",
            f"{figures['reports_per_s_firmware_clock']:.1f} /s",
            "target 50",
        ),
        ("report lines lost", f"{figures['report_lines_lost']}", "target 0"),
        ("lines refused (corrupted)", f"{figures['lines_refused']}", "target 0"),
    ]
    width = max(len(name) for name, _, _ in rows)
    for name, value, target in rows:
        print(f"{name:<{width}}  {value:<14}  {target}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
