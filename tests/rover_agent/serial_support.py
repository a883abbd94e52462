"""Test support for the serial backend: a fake firmware in Python behind a pseudo-terminal
(the real firmware in simavr is rover_agent.firmware.emulator).

The fake gives the backend a port path that is a symlink to its current pty, as udev gives
/dev/serial/by-id/...: "pulling the cable" closes the pty and removes the link, "plugging it
back" makes a new pty behind the same path.
"""

from __future__ import annotations

import contextlib
import os
import pty
import threading
import time
import tty
from pathlib import Path

from rover_agent.backends.serial_protocol import LineReader, encode, parse_line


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
        last_command = next_report = last_report = started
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
                # the wheels turned for the time that really passed since the last report: a
                # thread starved on a loaded machine reports late, never a burst of reports
                # whose ticks outrun their stamps
                dt, last_report = now - last_report, now
                for i in (0, 1):  # 12 rad/s at full PWM, 360 ticks a revolution
                    self.ticks[i] += round(self.motors[i] / 255 * 12 * 360 / 6.283 * dt)
                ms = int((now - started) * 1000)
                send("T", ms, self.ticks[0], self.ticks[1], 0, 7400, 4 if handshaken else 0)
                next_report = max(next_report + 1.0 / self.report_hz, now)
            time.sleep(0.002)
