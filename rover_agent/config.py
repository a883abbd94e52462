"""rover.json: what a person sets for one rover, validated so every error names its field.

    {"yard": "mini", "start": [1.0, 1.0, 90], "backend": "sim",
     "camera": {"source": "sim", "name": "front", "fps": 10, "width": 640, "height": 480,
                "jpeg_quality": 70, "capture_quality": 95,
                "mount": {"x": 0.05, "z": 0.2, "pitch_deg": 0}},
     "localizer": {"enabled": true, "detector": "spheres"},
     "max_speed_mps": 0.5, "deadman_s": 0.5, "odom_hz": 10, "seed": 1,
     "link": {"frames_per_s": 200, "frame_burst": 100, "events_per_s": 40, "event_burst": 100,
              "events_in_flight": 50}}

Every field is optional; unknown fields are refused (a misspelt one would otherwise be
ignored in silence). A fixed yard camera is `"backend": "none"` with `"fixed_camera": NAME`,
one of the yard's cameras.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, PositiveFloat, ValidationError

from localization.camera import CameraModel
from rover_agent.link import Pacing


class ConfigError(ValueError):
    """rover.json (or the command line) is wrong; the message names the file and field."""


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class Mount(_Strict):
    """Where the camera sits on the rover: optical centre [m] in the rover frame (x forward,
    y left, z up) and the optical axis' pitch (up +) and yaw (left +) [deg]."""

    x: float = 0.05
    y: float = 0.0
    z: float = 0.2
    pitch_deg: float = Field(default=0.0, ge=-90, le=90)
    yaw_deg: float = Field(default=0.0, ge=-180, le=180)


class CameraSettings(_Strict):
    source: str | None = None  # "sim", "v4l2:0", "picamera2", "none"; the command line wins
    name: str = Field(default="front", pattern=r"^[A-Za-z][A-Za-z0-9_\-]{0,63}$")
    fps: float = Field(default=10.0, gt=0, le=60)
    width: int = Field(default=640, ge=16, le=4096)
    height: int = Field(default=480, ge=16, le=4096)
    fov_deg: float = Field(default=60.0, gt=0, lt=179)
    jpeg_quality: int = Field(default=70, ge=1, le=100)
    capture_quality: int = Field(default=95, ge=1, le=100)
    # a simulated camera's pictures: as a real lens, light and mount would spoil them, in ways
    # the localizer is not told (localization's realistic render), or ideal
    realistic: bool = False
    # the lens' radial distortion as its calibration gives it (a simulated camera: none)
    k1: float = Field(default=0.0, ge=-1, le=1)
    k2: float = Field(default=0.0, ge=-1, le=1)
    mount: Mount = Mount()

    def model(self) -> CameraModel:
        m = self.mount
        return CameraModel(
            width=self.width, height=self.height, fov_deg=self.fov_deg,
            x=m.x, y=m.y, z=m.z, pitch_deg=m.pitch_deg, yaw_deg=m.yaw_deg, k1=self.k1, k2=self.k2,
        )  # fmt: skip


class LocalizerSettings(_Strict):
    enabled: bool = True
    detector: Literal["spheres", "apriltag"] = "spheres"
    tuning: str | None = None  # a localization tuning JSON file (localization/config/)


class SerialSettings(_Strict):
    """The Arduino of `--backend serial:PORT`: the wheels, the encoders, the link's pace."""

    baud: int = Field(default=115200, gt=0)
    wheel_radius_m: PositiveFloat = 0.05
    half_track_m: PositiveFloat = 0.1
    encoder_ticks_per_rev: PositiveFloat = 360.0  # quadrature edges a wheel revolution
    max_wheel_rad_s: PositiveFloat = 12.0  # a wheel's speed at full PWM
    report_hz: int = Field(default=50, ge=1, le=100)
    handshake_timeout_s: PositiveFloat = 5.0


class LinkSettings(_Strict):
    """The link's pace (rover_agent.link.Pacing): frames a second and at once, of them
    events, and events sent and not yet acknowledged. Kept below the server's limits, or it
    drops frames and bans a rover that keeps sending past them (and stores refused events
    out of their order); the defaults are inside its defaults."""

    frames_per_s: float = Field(default=Pacing.frames_per_s, ge=1, le=10_000)
    frame_burst: float = Field(default=Pacing.frame_burst, ge=1, le=10_000)
    events_per_s: float = Field(default=Pacing.events_per_s, ge=0.1, le=10_000)
    event_burst: float = Field(default=Pacing.event_burst, ge=1, le=10_000)
    events_in_flight: int = Field(default=Pacing.events_in_flight, ge=1, le=10_000)


class RoverConfig(_Strict):
    yard: str = Field(default="mini", min_length=1)
    start: tuple[float, float, float] | None = None  # x [m], y [m], heading [deg]; None: yard's
    backend: str | None = None  # "sim", "none", "serial:PORT"; the command line wins
    fixed_camera: str | None = None
    camera: CameraSettings = CameraSettings()
    localizer: LocalizerSettings = LocalizerSettings()
    serial: SerialSettings = SerialSettings()
    link: LinkSettings = LinkSettings()
    max_speed_mps: PositiveFloat = 0.5
    default_speed_mps: PositiveFloat = 0.2
    turn_rate_dps: PositiveFloat = 45.0
    deadman_s: PositiveFloat = 0.5
    odom_hz: float = Field(default=10.0, gt=0, le=200)
    status_hz: float = Field(default=1.0, gt=0, le=50)
    rover_radius_m: PositiveFloat = 0.15
    seed: int = 1


def describe(error: ValidationError, source: str) -> str:
    problems = []
    for item in error.errors():
        where = ".".join(str(part) for part in item["loc"]) or "(the document)"
        problems.append(f"field '{where}': {item['msg']}")
    return f"{source}: " + "; ".join(problems)


def config_from_dict(document: Any, source: str = "rover.json") -> RoverConfig:
    if not isinstance(document, dict):
        raise ConfigError(f"{source}: expected a JSON object")
    try:
        return RoverConfig.model_validate(document)
    except ValidationError as error:
        raise ConfigError(describe(error, source)) from None


def read_config(path: Path | None) -> RoverConfig:
    """rover.json as a RoverConfig (the defaults without a file)."""
    if path is None:
        return RoverConfig()
    try:
        document = json.loads(path.read_text(encoding="utf-8"))
    except OSError as error:
        raise ConfigError(f"--config {path}: cannot read it ({error.strerror})") from None
    except ValueError as error:
        raise ConfigError(f"--config {path}: not valid JSON ({error})") from None
    return config_from_dict(document, str(path))
