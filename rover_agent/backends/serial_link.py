"""The thin shell around `SerialProtocol`: a pyserial port on the event loop.

The port is read when the loop says it is readable (no thread, no polling). When it fails
(the USB cable pulled: a read error or end of file), the link closes it, tells its owner, and
tries to open it again every `retry_s` until it is back; each (re)connection shakes hands
anew. The firmware stops the motors by itself 500 ms after the last command, so nothing here
has to race the cable.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
from collections.abc import Callable
from typing import Any

from rover_agent.backends.serial_protocol import (
    Acked,
    Event,
    Handshaken,
    Refused,
    SerialProtocol,
    State,
    VersionMismatch,
)

log = logging.getLogger(__name__)

READ_CHUNK = 4096


class LinkError(Exception):
    """The port will not open, or the firmware does not answer (the message says which)."""


class SerialLink:
    """One serial port to the firmware; `on_event` gets every event, `on_state` each change of
    connection ("connected", "disconnected", "incompatible")."""

    def __init__(
        self,
        port: str,
        baud: int = 115200,
        on_event: Callable[[Event], None] | None = None,
        on_state: Callable[[str, str], None] | None = None,
        retry_s: float = 0.5,
        handshake_timeout_s: float = 5.0,
    ) -> None:
        self.port, self.baud = port, baud
        self.protocol = SerialProtocol()
        self.on_event = on_event or (lambda event: None)
        self.on_state = on_state or (lambda state, message: None)
        self.retry_s, self.handshake_timeout_s = retry_s, handshake_timeout_s
        self.connected = False
        self.disconnects = 0
        self._serial: Any = None
        self._waiters: dict[int, asyncio.Future[Event]] = {}
        self._handshake: asyncio.Future[Event] | None = None
        self._reconnect: asyncio.Task[None] | None = None
        self._closing = False

    # ---- opening and reopening ----

    async def open(self) -> Handshaken:
        """Open the port and shake hands; LinkError if either fails."""
        import serial  # pyserial: only a rover needs it

        try:
            self._serial = serial.serial_for_url(self.port, baudrate=self.baud, timeout=0)
        except (serial.SerialException, OSError, ValueError) as error:
            raise LinkError(f"serial port {self.port}: cannot open it ({error})") from None
        loop = asyncio.get_running_loop()
        self.protocol.reset_link()
        loop.add_reader(self._serial.fileno(), self._readable)
        try:
            return await self._shake_hands()
        except LinkError:
            self._close_port()
            raise

    async def _shake_hands(self) -> Handshaken:
        # An Uno resets when its port opens and its bootloader waits a moment before the
        # firmware runs: say hello until it answers.
        loop = asyncio.get_running_loop()
        deadline = loop.time() + self.handshake_timeout_s
        while loop.time() < deadline:
            self._handshake = loop.create_future()
            self._write(self.protocol.hello()[1])
            with contextlib.suppress(TimeoutError):
                answer = await asyncio.wait_for(asyncio.shield(self._handshake), 0.25)
                if isinstance(answer, VersionMismatch):
                    self.on_state("incompatible", answer.message)
                    raise LinkError(f"serial port {self.port}: {answer.message}")
                assert isinstance(answer, Handshaken)
                self.connected = True
                self.on_state("connected", f"firmware {answer.firmware} on {self.port}")
                return answer
            if self._serial is None:
                break
        raise LinkError(
            f"serial port {self.port}: no answer from the rover firmware within "
            f"{self.handshake_timeout_s:g} s (is the board flashed with rover_agent/firmware, "
            f"at {self.baud} baud?)"
        )

    def _lost(self, why: str) -> None:
        if self._serial is None:
            return
        self._close_port()
        self.disconnects += 1
        self.on_state("disconnected", f"serial port {self.port} lost ({why}); reconnecting")
        if not self._closing and (self._reconnect is None or self._reconnect.done()):
            self._reconnect = asyncio.get_running_loop().create_task(self._reconnect_loop())
            self._reconnect.add_done_callback(_log_failure)

    async def _reconnect_loop(self) -> None:
        while not self._closing:
            await asyncio.sleep(self.retry_s)
            try:
                await self.open()
                return
            except LinkError as error:
                log.debug("%s", error)
                if self.protocol.state is State.INCOMPATIBLE:
                    return  # a wrong firmware stays wrong until someone flashes it

    def _close_port(self) -> None:
        self.connected = False
        if self._serial is not None:
            with contextlib.suppress(Exception):
                asyncio.get_running_loop().remove_reader(self._serial.fileno())
            with contextlib.suppress(Exception):
                self._serial.close()
        self._serial = None
        for waiter in self._waiters.values():
            if not waiter.done():
                waiter.set_exception(LinkError(f"serial port {self.port} lost"))
        self._waiters.clear()

    async def close(self) -> None:
        self._closing = True
        if self._reconnect is not None:
            self._reconnect.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._reconnect
        self._close_port()

    # ---- bytes in and out ----

    def _readable(self) -> None:
        try:
            data = self._serial.read(READ_CHUNK)
        except Exception as error:  # pyserial raises SerialException or OSError (EIO)
            self._lost(str(error) or type(error).__name__)
            return
        if not data:  # readable yet empty: the other end is gone
            self._lost("end of file")
            return
        for event in self.protocol.receive(data):
            self._dispatch(event)

    def _dispatch(self, event: Event) -> None:
        if isinstance(event, Handshaken | VersionMismatch):
            if self._handshake is not None and not self._handshake.done():
                self._handshake.set_result(event)
        elif isinstance(event, Acked | Refused):
            waiter = self._waiters.pop(event.seq, None)
            if waiter is not None and not waiter.done():
                waiter.set_result(event)
        if self.connected and self.protocol.state is not State.READY:
            self.connected = False  # a reset: the firmware waits for a new hello
            loop = asyncio.get_running_loop()
            task = loop.create_task(self._rehandshake())
            task.add_done_callback(_log_failure)
        self.on_event(event)

    async def _rehandshake(self) -> None:
        try:
            await self._shake_hands()
        except LinkError as error:
            self._lost(str(error))

    def _write(self, data: bytes) -> bool:
        if self._serial is None:
            return False
        try:
            self._serial.write(data)
        except Exception as error:
            self._lost(str(error) or type(error).__name__)
            return False
        return True

    def send(self, packet: tuple[int, bytes]) -> bool:
        """Write a command from `self.protocol`; False when the port is down."""
        return self.connected and self._write(packet[1])

    async def request(self, packet: tuple[int, bytes], answer_within_s: float = 0.5) -> Event:
        """Write a command and wait for its answer (Acked or Refused); LinkError on none."""
        if not self.connected:
            raise LinkError(f"serial port {self.port} is not connected")
        seq = packet[0]
        waiter: asyncio.Future[Event] = asyncio.get_running_loop().create_future()
        self._waiters[seq] = waiter
        if not self._write(packet[1]):
            self._waiters.pop(seq, None)
            raise LinkError(f"serial port {self.port} lost")
        try:
            return await asyncio.wait_for(waiter, answer_within_s)
        except TimeoutError:
            message = f"serial port {self.port}: no answer in {answer_within_s:g} s"
            raise LinkError(message) from None
        finally:
            self._waiters.pop(seq, None)


def _log_failure(task: asyncio.Task[None]) -> None:
    if not task.cancelled() and task.exception() is not None:
        log.error("serial link task failed", exc_info=task.exception())
