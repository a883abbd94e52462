"""What a real camera does that its calibration and the localizer do not know.

With `RenderParams(realistic=True)` the renderer draws through a *true* camera drawn at random
(from its seed) around the model it was given: the lens's distortion, the focal length and the
image centre a little off the calibration, the mount turned by about a degree and shifted by
about a centimetre. The scene is lit unevenly across the yard and the light drifts over time,
with a slowly changing colour cast; turning smears the picture (motion blur over the exposure).
None of these values reach the localizer, which only has the CameraModel it was configured with.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from ..camera import CameraModel


@dataclass(frozen=True)
class RealismParams:
    """How far the true camera and scene are from the model (the draws' scales)."""

    k1_error_std: float = 0.01  # of the lens's radial distortion
    k2_error_std: float = 0.005
    focal_error_std: float = 0.003  # relative
    centre_error_std_px: float = 1.5
    mount_yaw_deg: float = 1.0  # the mount's yaw error, either way
    mount_pitch_std_deg: float = 0.5
    mount_offset_m: float = 0.01  # the mount's offset on the floor plane, any direction
    light_gradient: float = 0.25  # illumination varies +- this across the yard
    light_wavelength_m: float = 7.0
    light_drift: float = 0.12  # and +- this over time
    light_period_s: float = 45.0
    cast_std: float = 0.05  # per-channel colour gains
    cast_period_s: float = 70.0
    exposure_s: float = 0.02  # motion blur: image motion over this exposure
    frame_interval_s: float = 0.1  # time between two renders


@dataclass(frozen=True)
class Scene:
    """One draw of the true camera and the scene's lighting."""

    camera: CameraModel
    light_phase: tuple[float, float, float]
    cast_phase: tuple[float, float, float]
    cast_scale: tuple[float, float, float]


def draw_scene(model: CameraModel, params: RealismParams, seed: int) -> Scene:
    """The true camera around `model` and the lighting's phases, from `seed`."""
    rng = np.random.default_rng([seed, 31])
    k = model.matrix
    focal = float(k[0, 0]) * (1.0 + params.focal_error_std * float(rng.standard_normal()))
    centre = k[:2, 2] + params.centre_error_std_px * rng.standard_normal(2)
    direction = rng.uniform(0.0, 2.0 * math.pi)
    sign = 1.0 if rng.uniform() < 0.5 else -1.0
    camera = replace(
        model,
        fx=focal,
        fy=focal,
        cx=float(centre[0]),
        cy=float(centre[1]),
        k1=model.k1 + params.k1_error_std * float(rng.standard_normal()),
        k2=model.k2 + params.k2_error_std * float(rng.standard_normal()),
        yaw_deg=model.yaw_deg + sign * params.mount_yaw_deg,
        pitch_deg=model.pitch_deg + params.mount_pitch_std_deg * float(rng.standard_normal()),
        x=model.x + params.mount_offset_m * math.cos(direction),
        y=model.y + params.mount_offset_m * math.sin(direction),
    )
    light = tuple(float(v) for v in rng.uniform(0.0, 2.0 * math.pi, 3))
    cast = tuple(float(v) for v in rng.uniform(0.0, 2.0 * math.pi, 3))
    scale = tuple(float(v) for v in params.cast_std * (0.5 + rng.uniform(0.0, 1.0, 3)))
    return Scene(camera, light, cast, scale)  # type: ignore[arg-type]


def illumination(scene: Scene, params: RealismParams, x: float, y: float, time: float) -> float:
    """Light falling on a yard point (x, y) [m] at `time` [s], about 1."""
    a, b, c = scene.light_phase
    wave = 2.0 * math.pi / params.light_wavelength_m
    space = math.sin(wave * x + a) * math.cos(wave * 0.8 * y + b)
    drift = math.sin(2.0 * math.pi * time / params.light_period_s + c)
    return 1.0 + params.light_gradient * space + params.light_drift * drift


def colour_cast(scene: Scene, params: RealismParams, time: float) -> np.ndarray:
    """(3,) BGR gains of the white balance at `time` [s]."""
    phase = 2.0 * math.pi * time / params.cast_period_s
    return np.array(
        [
            1.0 + s * math.sin(phase + p)
            for s, p in zip(scene.cast_scale, scene.cast_phase, strict=True)
        ],
        np.float32,
    )


def light_direction(time: float, period_s: float) -> tuple[float, float, float]:
    """Shading weights (x, y, facing) of the light on a ball, swinging slowly over time."""
    swing = 0.35 * math.sin(2.0 * math.pi * time / (1.7 * period_s))
    return -0.35 + swing, -0.75, 0.55


def blur_kernel(length_px: float) -> np.ndarray | None:
    """A horizontal box of `length_px` (fractional ends), or None if under a pixel."""
    if length_px < 1.0:
        return None
    full = math.floor(length_px)
    size = full + 2 if full % 2 else full + 1
    kernel = np.zeros((1, size), np.float32)
    centre = size // 2
    half = length_px / 2.0
    for i in range(size):
        left, right = i - centre - 0.5, i - centre + 0.5
        kernel[0, i] = max(0.0, min(right, half) - max(left, -half))
    return kernel / kernel.sum()
