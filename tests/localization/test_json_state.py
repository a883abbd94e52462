"""JSON save and load: every stateful class restores its behaviour exactly; tuning errors."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from localization.camera import CameraModel
from localization.jsonconf import ConfigError, dataclass_to_dict
from localization.localizer import Localizer, LocalizerConfig, load_config
from localization.sim.body import BodyParams, DiffDriveBody
from localization.sim.render import CameraRenderer, RenderParams

DEFAULT_CONFIG = Path(__file__).parents[2] / "localization" / "config" / "default.json"


def _through_json(data: dict) -> dict:
    return json.loads(json.dumps(data))


def test_the_shipped_tuning_file_is_the_default_configuration():
    assert load_config(DEFAULT_CONFIG) == LocalizerConfig()


def test_a_config_round_trips(tmp_path: Path):
    config = LocalizerConfig(detector="apriltag", camera=CameraModel(pitch_deg=-5.0))
    path = tmp_path / "tuning.json"
    path.write_text(json.dumps(dataclass_to_dict(config)))
    assert load_config(path) == config


@pytest.mark.parametrize(
    ("document", "field"),
    [
        ({"matcher": {"gate_chi2": "high"}}, "matcher.gate_chi2"),
        ({"filter": {"geometry": {"wheel_radius": -1.0}}}, "filter.geometry"),
        ({"memory": {"max_std": 0.3, "colour": 1}}, "memory.colour"),
        ({"camera": {"width": 640.5}}, "camera.width"),
        ({"detector": "lidar"}, "detector"),
        ({"filter": {"initial_std": [1.0, 2.0]}}, "filter.initial_std"),
    ],
)
def test_a_bad_tuning_file_names_the_file_and_the_field(tmp_path: Path, document, field):
    path = tmp_path / "tuning.json"
    path.write_text(json.dumps(document))
    with pytest.raises(ConfigError) as raised:
        load_config(path)
    assert str(path) in str(raised.value) and field in str(raised.value)


def test_the_body_round_trips_exactly(mini):
    body = DiffDriveBody.at_start(mini, BodyParams(), seed=3)
    for _ in range(5):
        body.step(5.0, 6.0, 0.1)
    copy = DiffDriveBody.from_dict(mini, _through_json(body.to_dict()))
    for _ in range(20):
        a, b = body.step(4.0, 7.0, 0.1), copy.step(4.0, 7.0, 0.1)
        assert a == b
    assert np.array_equal(body.pose, copy.pose)


@pytest.mark.parametrize("realistic", [False, True])
def test_the_renderer_round_trips_exactly(mini, realistic: bool):
    renderer = CameraRenderer(mini, CameraModel(), RenderParams(realistic=realistic), seed=4)
    pose = np.array([1.0, 1.0, 0.0])
    renderer.render(pose)
    copy = CameraRenderer.from_dict(mini, _through_json(renderer.to_dict()))
    turned = pose + np.array([0.0, 0.0, 0.1])  # the blur needs the last pose too
    assert np.array_equal(renderer.render(turned), copy.render(turned))


def test_the_path_follower_round_trips_exactly(mini):
    from localization.odometry import WheelGeometry
    from localization.sim import PathFollower, path_start_pose
    from localization.sim.drive import FollowerParams

    points = mini.paths["lap"]
    body = DiffDriveBody(mini, BodyParams(), path_start_pose(points), seed=8)
    follower = PathFollower(points, 2, WheelGeometry(), FollowerParams())
    for _ in range(150):
        command = follower.command(body.pose)
        assert command is not None
        body.step(*command, 0.1)
    copy = PathFollower.from_dict(_through_json(follower.to_dict()))
    for _ in range(50):
        command = follower.command(body.pose)
        assert command is not None and copy.command(body.pose) == command
        body.step(*command, 0.1)


def _drive(localizer, body, renderer, steps):
    estimates = []
    for _ in range(steps):
        step = body.step(6.0, 6.5, 0.1)
        localizer.on_odometry(step.odometry)
        estimates.append(localizer.on_image(renderer.render(body.pose)))
    return estimates


@pytest.mark.parametrize("detector", ["spheres", "apriltag"])
def test_the_localizer_round_trips_exactly(mini, detector: str):
    config = LocalizerConfig(detector=detector)
    localizer = Localizer.for_yard(mini, config)
    body = DiffDriveBody(mini, BodyParams(), np.array([1.0, 1.0, 0.3]), seed=5)
    renderer = CameraRenderer(mini, config.camera, RenderParams(realistic=True), seed=6)
    _drive(localizer, body, renderer, 8)
    copy = Localizer.from_dict(_through_json(localizer.to_dict()))
    body_copy = DiffDriveBody.from_dict(mini, _through_json(body.to_dict()))
    renderer_copy = CameraRenderer.from_dict(mini, _through_json(renderer.to_dict()))
    for a, b in zip(
        _drive(localizer, body, renderer, 6),
        _drive(copy, body_copy, renderer_copy, 6),
        strict=True,
    ):
        assert np.array_equal(a.pose, b.pose) and np.array_equal(a.cov, b.cov)
        assert a.status == b.status and a.observations == b.observations
    assert math.isfinite(float(localizer.filter.x[0]))
