"""Test support for the serial backend: a fake firmware in Python behind a pseudo-terminal,
and the real firmware in simavr (rover_agent/firmware/sim/harness.c).

Both give the backend a port path that is a symlink to the current pty, as udev gives
/dev/serial/by-id/...: "pulling the cable" closes the pty and removes the link, "plugging it
back" makes a new pty behind the same path.
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import pty
import shutil
import subprocess
import threading
import time
import tty
from collections.abc import Callable
from pathlib import Path

from rover_agent.backends.serial_protocol import LineReader, encode, parse_line

FIRMWARE_DIR = Path(__file__).resolve().parents[2] / "rover_agent" / "firmware"


class FakeFirmware:
    """The firmware's protocol in Python: handshake, M/X/S/R/P, reports, the 500 ms watchdog.

    `motors` is what it drives now; `log` the verbs it accepted; `refused` lines it refused.
    """

    def __init__(self, link: Path, protocol: int = 1, report_hz: int = 50) -> None:
        self.link, self.protocol, self.report_hz = link, protocol, report_hz
        self.motors = (0, 0)
        self.ticks = [0, 0]
        self.log: list[str] = []
        self.refused: list[int] = []
        self.watchdog_stops = 0
        self._lock = threading.Lock()
        self._master = self._slave = -1
        self._thread: threading.Thread | None = None
        self._running = False

    def plug(self) -> None:
        master, slave = pty.openpty()
        tty.setraw(slave)
        name = os.ttyname(slave)
        self._slave = slave  # held open, as a device node exists while it is plugged in
        with contextlib.suppress(FileNotFoundError):
            self.link.unlink()
        self.link.symlink_to(name)
        self._master = master
        self._running = True
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def unplug(self) -> None:
        self._running = False
        if self._thread is not None:
            self._thread.join(2)
        for fd in (self._master, self._slave):
            with contextlib.suppress(OSError):
                os.close(fd)
        with contextlib.suppress(FileNotFoundError):
            self.link.unlink()

    def inject(self, data: bytes) -> None:
        """Bytes from the 'firmware' as they are: noise on the line."""
        os.write(self._master, data)

    def _send(self, seq: int, verb: str, *args: int) -> None:
        with contextlib.suppress(OSError):
            os.write(self._master, encode(verb, seq, *args))

    def _run(self) -> None:
        reader, tx, handshaken = LineReader(), 0, False
        started = time.monotonic()
        last_command = next_report = started
        os.set_blocking(self._master, False)

        def send(verb: str, *args: int) -> None:
            nonlocal tx
            self._send(tx, verb, *args)
            tx = (tx + 1) % 65536

        send("B", self.protocol, self.protocol, 0, 2)
        while self._running:
            now = time.monotonic()
            try:
                data = os.read(self._master, 4096)
            except BlockingIOError:
                data = b""
            except OSError:
                return
            for line in reader.feed(data):
                frame = line if isinstance(line, int) else parse_line(line)
                if isinstance(frame, int):
                    self.refused.append(int(frame))
                    send("E", int(frame), len(self.refused))
                    continue
                if frame.verb == "H":
                    handshaken = frame.args == (self.protocol,)
                    send("V", frame.seq, self.protocol, self.protocol, 0, 2)
                    continue
                if not handshaken:
                    send("N", frame.seq, 3)
                    continue
                with self._lock:
                    if frame.verb == "M":
                        self.motors = (frame.args[0], frame.args[1])
                    elif frame.verb == "X":
                        self.motors = (0, 0)
                    elif frame.verb == "R":
                        self.report_hz = frame.args[0]
                    self.log.append(frame.verb)
                last_command = now
                send("A", frame.seq)
            if self.motors != (0, 0) and now - last_command > 0.5:
                self.motors = (0, 0)
                self.watchdog_stops += 1
                send("W", int((now - last_command) * 1000))
            if self.report_hz and now >= next_report:
                dt = 1.0 / self.report_hz
                for i in (0, 1):  # 12 rad/s at full PWM, 360 ticks a revolution
                    self.ticks[i] += round(self.motors[i] / 255 * 12 * 360 / 6.283 * dt)
                ms = int((now - started) * 1000)
                send("T", ms, self.ticks[0], self.ticks[1], 0, 7400, 4 if handshaken else 0)
                next_report += dt
            time.sleep(0.002)


async def eventually(predicate: Callable[[], bool], within_s: float = 3.0) -> bool:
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
        ["make", "-s", "-C", str(FIRMWARE_DIR), f"BUILD={build}", "all", "harness"],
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
