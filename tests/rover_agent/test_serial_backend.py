"""The serial backend against a fake firmware behind a pseudo-terminal (fast)."""

from __future__ import annotations

import asyncio
import math

import pytest

from rover_agent.backends.base import BackendError
from rover_agent.backends.serial_backend import SerialBackend, pwm_for
from rover_agent.config import SerialSettings
from rover_agent.firmware.emulator import eventually
from tests.rover_agent.serial_support import FakeFirmware

SETTINGS = SerialSettings(handshake_timeout_s=1.0)


@pytest.fixture
def firmware(tmp_path):
    fake = FakeFirmware(tmp_path / "ttyACM-rover")
    fake.plug()
    yield fake
    fake.unplug()


async def test_drives_the_wheels_and_reads_odometry_back(firmware):
    backend = SerialBackend(str(firmware.link), SETTINGS)
    await backend.start()
    try:
        await backend.drive(0.3, 0.0, 0.1)
        assert await eventually(lambda: firmware.motors != (0, 0))
        wheel = 0.3 / SETTINGS.wheel_radius_m
        expected = pwm_for(wheel, SETTINGS.max_wheel_rad_s)
        assert firmware.motors == (expected, expected)
        for _ in range(3):  # driving on, a command every 0.1 s (the firmware's watchdog is 0.5 s)
            await asyncio.sleep(0.1)
            reading = await backend.drive(0.3, 0.0, 0.1)
        assert reading.health == "ok" and reading.battery_voltage == pytest.approx(7.4)
        assert reading.odometry is not None
        left, right = reading.odometry.speeds
        assert left == pytest.approx(wheel, rel=0.15) and right == pytest.approx(wheel, rel=0.15)
        await backend.stop_motors()
        assert await eventually(lambda: firmware.motors == (0, 0))
    finally:
        await backend.close()


async def test_a_turn_drives_the_wheels_apart(firmware):
    backend = SerialBackend(str(firmware.link), SETTINGS)
    await backend.start()
    try:
        await backend.drive(0.0, math.radians(45), 0.1)
        assert await eventually(lambda: firmware.motors != (0, 0))
        left, right = firmware.motors
        assert left < 0 < right and left == -right
    finally:
        await backend.close()


async def test_a_pulled_cable_is_reported_and_the_link_recovers(firmware):
    backend = SerialBackend(str(firmware.link), SETTINGS)
    await backend.start()
    try:
        await backend.drive(0.2, 0.0, 0.1)
        assert await eventually(lambda: firmware.motors != (0, 0))
        firmware.unplug()
        assert await eventually(lambda: not backend.link.connected)
        reading = await backend.drive(0.2, 0.0, 0.1)
        assert reading.health == "error" and "lost" in reading.health_message
        assert reading.battery_voltage is None
        firmware.plug()  # a new pty behind the same path, as udev gives it
        assert await eventually(lambda: backend.link.connected)
        await backend.drive(0.2, 0.0, 0.1)
        assert await eventually(lambda: firmware.motors != (0, 0))
        assert (await backend.drive(0.2, 0.0, 0.1)).health != "error"
        assert backend.link.disconnects == 1
    finally:
        await backend.close()


async def test_the_fake_firmware_watchdog_stops_a_silent_host(firmware):
    backend = SerialBackend(str(firmware.link), SETTINGS)
    await backend.start()
    try:
        await backend.drive(0.2, 0.0, 0.1)
        assert await eventually(lambda: firmware.motors != (0, 0))
        assert await eventually(lambda: backend.stops_by_watchdog == 1)
        reading = await backend.drive(0.0, 0.0, 0.1)
        assert reading.health == "warning" and "watchdog" in reading.health_message
    finally:
        await backend.close()


async def test_garbage_from_the_firmware_is_counted_and_refused(firmware):
    backend = SerialBackend(str(firmware.link), SETTINGS)
    await backend.start()
    try:
        firmware.inject(b"\x00\xff garbage\nT 1 2 3*0000\n" + b"x" * 500 + b"\n")
        counts = backend.link.protocol.counts
        assert await eventually(lambda: counts["refused_too_long"] == 1)
        assert counts["refused_garbage"] == 1 and counts["refused_checksum"] == 1
        reading = await backend.drive(0.0, 0.0, 0.1)
        assert reading.health == "warning" and "corrupted" in reading.health_message
    finally:
        await backend.close()


async def test_a_firmware_of_another_version_is_refused_naming_what_fits(tmp_path):
    fake = FakeFirmware(tmp_path / "tty-old", protocol=2)
    fake.plug()
    try:
        backend = SerialBackend(str(fake.link), SETTINGS)
        with pytest.raises(BackendError, match=r"speaks protocol 2.*speaks protocol 1"):
            await backend.start()
        assert fake.log == []  # nothing was acted on
    finally:
        fake.unplug()


async def test_no_port_or_no_answer_is_a_clear_error(tmp_path):
    with pytest.raises(BackendError, match="cannot open it"):
        await SerialBackend(str(tmp_path / "nothing-here"), SETTINGS).start()
