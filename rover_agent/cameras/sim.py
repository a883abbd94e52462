"""`sim`: the yard rendered through the camera model, from the simulated body's true pose.

On a rover the pose is the simulated body's (the backend must be `sim`); on a fixed yard camera
(`fixed_camera` in rover.json) it is the yard camera's own place, height and tilt.
"""

from __future__ import annotations

import math
import time

import numpy as np

from localization.camera import CameraModel
from localization.sim.render import CameraRenderer, RenderParams
from rover_agent.cameras.base import CameraContext, CameraError

RENDER_SEED_OFFSET = 1000  # the renderer's noise is independent of the body's


class SimCamera:
    def __init__(
        self,
        name: str,
        model: CameraModel,
        renderer: CameraRenderer,
        pose_source: CameraContext | None,
        fixed_pose: np.ndarray | None,
    ) -> None:
        self.name, self.model, self.renderer = name, model, renderer
        self._context = pose_source
        self.fixed_pose = fixed_pose
        self.taken = 0.0
        self._due: tuple[float, np.ndarray] | None = None

    def trigger(self) -> None:
        # the body's pose is read here, on the loop that moves it, so the picture shows the
        # body exactly where the odometry handed over with it left it; the body moves in
        # steps, so that is where it is at this instant too
        self._due = (time.time(), self._pose())

    def grab(self) -> np.ndarray:
        due, self._due = self._due, None
        self.taken, pose = due if due is not None else (time.time(), self._pose())
        try:
            return self.renderer.render(pose)
        except Exception as error:  # a renderer bug must not stop the rover driving
            raise CameraError(f"the simulated camera failed to render: {error!r}") from error

    def _pose(self) -> np.ndarray:
        if self.fixed_pose is not None:
            return self.fixed_pose
        assert self._context is not None
        pose = self._context.backend.true_pose()
        if pose is None:
            raise CameraError("the sim camera needs the sim backend (or a fixed_camera)")
        return pose

    def close(self) -> None:
        return None


def make_sim_camera(arg: str, context: CameraContext) -> SimCamera:
    if arg:
        raise CameraError(f"camera 'sim' takes no argument, got 'sim:{arg}'")
    config, yard = context.config, context.yard
    seed = config.seed + RENDER_SEED_OFFSET
    if config.fixed_camera is not None:
        fixed = next((c for c in yard.cameras if c.name == config.fixed_camera), None)
        if fixed is None:
            names = ", ".join(c.name for c in yard.cameras) or "none"
            raise CameraError(
                f"fixed_camera {config.fixed_camera!r}: yard {yard.name} has no such camera "
                f"(its cameras: {names})"
            )
        width, height = fixed.resolution
        # the camera sits on a "rover" at its own place: mount at the origin, at its height
        model = CameraModel(
            width=width, height=height, fov_deg=fixed.fov_deg, x=0.0, y=0.0, z=fixed.z,
            pitch_deg=fixed.pitch_deg,
        )  # fmt: skip
        pose = np.array([fixed.x, fixed.y, math.radians(fixed.heading_deg)])
        renderer = CameraRenderer(yard, model, RenderParams(), seed)
        return SimCamera(fixed.name, model, renderer, None, pose)
    model = config.camera.model()
    renderer = CameraRenderer(yard, model, RenderParams(realistic=config.camera.realistic), seed)
    return SimCamera(config.camera.name, model, renderer, context, None)
