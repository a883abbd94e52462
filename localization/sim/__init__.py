"""The simulator: a differential-drive rover in a yard and the images its camera would take.

How to drive it (what `rover_agent`'s simulated backend does)::

    from localization.yard import load_yard
    from localization.camera import CameraModel
    from localization.sim import BodyParams, DiffDriveBody, CameraRenderer, RenderParams

    yard = load_yard("mini")
    body = DiffDriveBody.at_start(yard, BodyParams(), seed=1)
    camera = CameraRenderer(yard, CameraModel(), RenderParams(), seed=2)

    step = body.step(left=6.0, right=6.0, dt=0.1)   # wheel speeds [rad/s] for dt [s]
    step.odometry      # WheelOdometry(dt, left, right): encoder increments [rad]
    step.odometry.speeds   # measured wheel speeds (left, right) [rad/s]
    step.collided      # True if a wall or an obstacle stopped the body
    body.pose          # true (x, y, heading) [m, m, rad], the ground truth
    image = camera.render(body.pose)   # BGR uint8 (480, 640, 3), noisy
    # RenderParams(realistic=True): a true camera, light and motion the localizer is not told

Wheel speeds for a forward speed v [m/s] and a turn rate omega [rad/s] come from
`localization.odometry.wheel_speeds_for(v, omega, BodyParams().geometry)`. The localizer takes
exactly these two things, `Localizer.on_odometry(step.odometry)` and `Localizer.on_image(image)`,
as it would from real encoders and a real camera. `body.teleport(pose)` moves the body without
odometry. Both objects save and restore their whole state (`to_dict` / `from_dict`). A fixed
yard camera renders through a CameraModel at its height and pitch placed at its (x, y) with
`render(np.array([x, y, heading]))` (see `yard_camera_model`).
"""

from __future__ import annotations

import math

import numpy as np

from ..camera import CameraModel
from ..yard import YardCamera
from .body import BodyParams, DiffDriveBody, StepResult
from .drive import PathFollower, path_start_pose
from .realism import RealismParams
from .render import CameraRenderer, RenderParams


def yard_camera_model(camera: YardCamera) -> tuple[CameraModel, np.ndarray]:
    """A fixed yard camera as a CameraModel and the floor pose (3,) to render it from."""
    model = CameraModel(
        width=camera.resolution[0],
        height=camera.resolution[1],
        fov_deg=camera.fov_deg,
        x=0.0,
        y=0.0,
        z=camera.z,
        pitch_deg=camera.pitch_deg,
        k1=0.0,
        k2=0.0,
    )
    return model, np.array([camera.x, camera.y, math.radians(camera.heading_deg)])


__all__ = [
    "BodyParams",
    "CameraRenderer",
    "DiffDriveBody",
    "PathFollower",
    "RealismParams",
    "RenderParams",
    "StepResult",
    "path_start_pose",
    "yard_camera_model",
]
