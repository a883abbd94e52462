"""Cameras by name: `sim` (rendered), and `v4l2:N`, `picamera2` on a Raspberry Pi."""

from __future__ import annotations

from rover_agent.cameras.base import Camera, CameraContext, CameraError, CameraFactory
from rover_agent.cameras.sim import make_sim_camera

CAMERAS: dict[str, CameraFactory] = {"sim": make_sim_camera}


def make_camera(spec: str, context: CameraContext) -> Camera:
    """The camera named by `spec` ("sim", "v4l2:0", "picamera2")."""
    name, _, arg = spec.partition(":")
    factory = CAMERAS.get(name)
    if factory is None:
        known = ", ".join(sorted([*CAMERAS, "none"]))
        raise CameraError(f"unknown camera {spec!r}; the cameras are: {known}")
    return factory(arg, context)


__all__ = ["CAMERAS", "Camera", "CameraContext", "CameraError", "make_camera"]
