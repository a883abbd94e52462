"""The real firmware, built with avr-gcc, in simavr with its UART on a pseudo-terminal,
driven by the real serial backend."""

from __future__ import annotations

import asyncio
import time

import pytest

from rover_agent.backends.serial_backend import SerialBackend, pwm_for
from rover_agent.config import SerialSettings
from rover_agent.firmware.emulator import (
    EmulatedRover,
    build_firmware,
    eventually,
    simavr_missing,
)

pytestmark = pytest.mark.slow

MISSING = simavr_missing()
SETTINGS = SerialSettings(handshake_timeout_s=3.0)


@pytest.fixture(scope="module")
def images(tmp_path_factory):
    if MISSING:
        pytest.skip(f"the firmware cannot be emulated here: {MISSING} (.ci/run installs it)")
    return build_firmware(tmp_path_factory.mktemp("firmware"))


@pytest.fixture
async def rover(images, tmp_path):
    elf, harness = images
    emulated = EmulatedRover(elf, harness, tmp_path / "ttyACM0")
    backend = SerialBackend(str(emulated.link), SETTINGS)
    await backend.start()
    yield emulated, backend
    await backend.close()
    emulated.close()


async def drive_for(backend: SerialBackend, v: float, omega: float, seconds: float):
    """A command every 0.1 s for `seconds`, as the daemon's control loop sends them: counted
    in commands, not wall time, so a loaded machine still sends all of them."""
    readings = []
    for _ in range(round(seconds / 0.1)):
        readings.append(await backend.drive(v, omega, 0.1))
        await asyncio.sleep(0.1)
    return readings


async def drive_until(
    rover: tuple[EmulatedRover, SerialBackend], v: float, omega: float, motors, within_s: float
) -> bool:
    """Commands every 0.1 s, as `drive_for`, until the chip's `motors` are what is asked:
    waiting without commands, a loaded machine's slow emulator could stay silent past the
    watchdog's 0.5 s and stop the motors again before the next drive."""
    emulated, backend = rover
    deadline = time.monotonic() + within_s
    while not motors(emulated.motors):
        if time.monotonic() > deadline:
            return False
        await backend.drive(v, omega, 0.1)
        await asyncio.sleep(0.1)
    return True


async def test_handshake_then_motors_follow_commands_and_encoders_count(rover):
    emulated, backend = rover
    assert backend.link.protocol.firmware == "1.0"
    await drive_for(backend, 0.3, 0.0, 0.5)
    wheel = 0.3 / SETTINGS.wheel_radius_m
    pwm = pwm_for(wheel, SETTINGS.max_wheel_rad_s)
    assert await drive_until(rover, 0.3, 0.0, lambda m: m == (pwm, pwm), 30.0), emulated.motors
    # the harness turns a wheel at PWM/255 of 12 rad/s; the encoders tell the backend. Measured
    # once the chip has the speed (a loaded machine's slow emulator takes the first commands
    # late, so the first readings of a fixed count may still be spinning up)
    readings = await drive_for(backend, 0.3, 0.0, 1.0)
    steady = [r.odometry for r in readings[1:] if r.odometry and r.odometry.dt > 0]
    left = sum(o.left for o in steady) / sum(o.dt for o in steady)
    assert left == pytest.approx(pwm / 255 * 12.0, rel=0.1)
    assert readings[-1].health == "ok" and readings[-1].battery_voltage == pytest.approx(7.4, 0.05)
    await drive_for(backend, 0.0, 0.5, 0.3)
    assert await emulated.wait_motors(lambda m: m[0] < 0 < m[1], 30.0), emulated.motors
    await backend.stop_motors()
    assert await emulated.wait_motors(lambda m: m == (0, 0), 30.0)


async def test_the_watchdog_stops_the_motors_when_commands_stop(rover):
    emulated, backend = rover
    await drive_for(backend, 0.3, 0.0, 0.5)
    assert backend.latest is not None
    last_seen_ms = backend.latest.ms  # a report from after the last command was sent
    assert emulated.motors != (0, 0)
    # as if the cable were pulled: nothing more is sent. Timed on the emulated chip's clock,
    # which runs slower than the wall's on a loaded machine.
    assert await emulated.wait_motors(lambda m: m == (0, 0), 30.0)
    stopped_at_ms = emulated.history[-1][0]
    assert stopped_at_ms - last_seen_ms < 500 + 60  # within the watchdog (and a report period)
    assert await eventually(lambda: backend.stops_by_watchdog == 1)
    assert 500 <= (backend.watchdog_silent_ms or 0) <= 510
    reading = await backend.drive(0.0, 0.0, 0.1)
    assert reading.health == "warning" and "watchdog" in reading.health_message


async def test_corrupted_lines_are_refused_and_nothing_is_acted_on(rover):
    emulated, backend = rover
    protocol = backend.link.protocol
    good = protocol.motors(200, 200)[1]
    backend.link._write(good[:-3] + b"00\n")  # checksum broken
    backend.link._write(b"M 9 200 200\n")  # no checksum
    backend.link._write(b"M " + b"9" * 200 + b"\n")  # over-long
    backend.link._write(b"\x01\x02\x03\n")  # garbage
    deadline = time.monotonic() + 30
    kinds = ("checksum", "syntax", "too_long", "garbage")
    while time.monotonic() < deadline:
        if all(protocol.counts[f"firmware_refused_{k}"] for k in kinds):
            break
        await asyncio.sleep(0.02)
    assert {k: protocol.counts[f"firmware_refused_{k}"] for k in kinds} == dict.fromkeys(kinds, 1)
    assert emulated.motors == (0, 0)


async def test_a_firmware_reset_is_reported_and_the_handshake_redone(rover):
    emulated, backend = rover
    await drive_for(backend, 0.2, 0.0, 0.3)
    emulated.command("reset")
    assert await emulated.wait_motors(lambda m: m == (0, 0), 30.0)
    readings = await drive_for(backend, 0.2, 0.0, 1.0)
    deadline = time.monotonic() + 30  # the new handshake takes longer on a loaded machine
    while emulated.motors == (0, 0) or not any("restarted" in r.health_message for r in readings):
        assert time.monotonic() < deadline, readings[-1]
        readings += await drive_for(backend, 0.2, 0.0, 0.1)
    assert backend.link.protocol.counts["resets"] == 1


async def test_the_range_sensor_stops_forward_motion(rover):
    emulated, backend = rover
    emulated.command("range 100")
    readings = []

    async def blocked() -> bool:  # driving forwards all along, as a script would
        readings.append(await backend.drive(0.2, 0.0, 0.1))
        return emulated.motors == (0, 0) and readings[-1].collided

    deadline = time.monotonic() + 30  # the emulator may run slower than real time
    while not await blocked():
        assert time.monotonic() < deadline, readings[-1]
        await asyncio.sleep(0.1)
    assert readings[-1].range_m == pytest.approx(0.1, abs=0.01)
    emulated.command("range 0")
    assert await eventually(lambda: emulated.motors == (0, 0), 0.1)
    deadline = time.monotonic() + 30
    while emulated.motors == (0, 0):
        assert time.monotonic() < deadline
        await backend.drive(0.2, 0.0, 0.1)
        await asyncio.sleep(0.1)


async def test_the_gripper_servo_follows_its_command(rover):
    emulated, backend = rover
    assert await eventually(lambda: emulated.servo_us == 1500)  # centred at boot
    await backend.set_gripper(180)
    assert await eventually(lambda: emulated.servo_us == 2000)  # a 2 ms pulse
    await backend.set_gripper(0)
    assert await eventually(lambda: emulated.servo_us == 1000)
