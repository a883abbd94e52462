"""The rover firmware run in simavr: the real image, its UART on a pseudo-terminal.

`sim/harness.c` puts the motors, encoders, range sensor and battery around the emulated chip
and holds it to real time; `EmulatedRover` builds nothing, runs the harness and follows the
motors it reports. Used by the tests and bench/serial.py, and handy by hand:

    python -c 'from rover_agent.firmware.emulator import *; ...'

Needs gcc-avr, avr-libc and libsimavr-dev (Debian); `simavr_missing()` says which is absent.
The port path it gives is a symlink to the pty, as udev gives /dev/serial/by-id/....
"""

from __future__ import annotations

import asyncio
import contextlib
import shutil
import subprocess
import threading
import time
from collections.abc import Callable
from pathlib import Path

DIRECTORY = Path(__file__).resolve().parent


async def eventually(predicate: Callable[[], bool], within_s: float = 30.0) -> bool:
    """Whether `predicate` comes true within `within_s` seconds (checked every 5 ms)."""
    deadline = time.monotonic() + within_s
    while True:
        if predicate():
            return True
        if time.monotonic() > deadline:
            return False
        await asyncio.sleep(0.005)


def simavr_missing() -> str | None:
    """Why the real firmware cannot run here, or None."""
    for tool, package in (("avr-gcc", "gcc-avr"), ("cc", "gcc")):
        if shutil.which(tool) is None:
            return f"{tool} is not installed (Debian package {package})"
    if not Path("/usr/lib/avr/include/avr/io.h").exists():
        return "avr-libc is not installed (Debian package avr-libc)"
    if not Path("/usr/include/simavr/sim_avr.h").exists():
        return "simavr's headers are not installed (Debian package libsimavr-dev)"
    return None


def build_firmware(build: Path) -> tuple[Path, Path]:
    """The firmware image and the simavr harness, built into `build`."""
    subprocess.run(
        ["make", "-s", "-C", str(DIRECTORY), f"BUILD={build}", "all", "harness"],
        check=True, capture_output=True,
    )  # fmt: skip
    return build / "rover.elf", build / "harness"


class EmulatedRover:
    """The real firmware in simavr; `motors` follows what the harness reports."""

    def __init__(self, elf: Path, harness: Path, link: Path) -> None:
        self.link = link
        self.process = subprocess.Popen(
            [str(harness), str(elf)], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL, text=True, bufsize=1,
        )  # fmt: skip
        assert self.process.stdout is not None
        first = ""
        for _ in range(20):  # simavr says a few things of its own first
            first = self.process.stdout.readline()
            if first.startswith("PTY ") or not first:
                break
        if not first.startswith("PTY "):
            self.close()
            raise RuntimeError(f"the simavr harness did not start: {first!r}")
        with contextlib.suppress(FileNotFoundError):
            link.unlink()
        link.symlink_to(first.split()[1])
        self.motors = (0, 0)
        self.servo_us = 0
        self.history: list[tuple[float, tuple[int, int]]] = []  # (firmware ms, motors)
        self._thread = threading.Thread(target=self._watch, daemon=True)
        self._thread.start()

    def _watch(self) -> None:
        assert self.process.stdout is not None
        for line in self.process.stdout:
            parts = line.split()
            if parts and parts[0] == "MOTOR":
                self.motors = (int(parts[2]), int(parts[3]))
                self.history.append((float(parts[1]), self.motors))
            elif parts and parts[0] == "SERVO":
                self.servo_us = int(parts[2])

    def command(self, text: str) -> None:
        assert self.process.stdin is not None
        self.process.stdin.write(text + "\n")
        self.process.stdin.flush()

    async def wait_motors(
        self, predicate: Callable[[tuple[int, int]], bool], within_s: float
    ) -> bool:
        return await eventually(lambda: predicate(self.motors), within_s)

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self.command("quit")
        try:
            self.process.wait(3)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()
        with contextlib.suppress(FileNotFoundError):
            self.link.unlink()
