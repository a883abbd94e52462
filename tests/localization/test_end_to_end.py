"""End to end in the simulator: drive, localize from rendered frames, recover from faults."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from localization import evaluate
from localization.localizer import Localizer, LocalizerConfig
from localization.sim import BodyParams, CameraRenderer, DiffDriveBody, RenderParams


@pytest.mark.slow
def test_a_lap_of_the_mini_yard_is_accurate_and_honest_about_it(mini):
    # the realistic render: a camera, light and motion the localizer is not told about
    scores, _ = evaluate.run(mini, "lap", seed=7, detector="spheres", laps=1)
    assert scores["render"] == "realistic"
    assert scores["position_rmse_m"] < 0.06
    assert scores["heading_rmse_deg"] < 3.0
    # consistency: the errors are about as large as the covariance says (3 for 3 dof)
    assert 1.0 < scores["nees_mean"] < 6.0
    assert scores["inside_99_share"] > 0.85
    assert scores["position_rmse_m"] * 3 < scores["odometry_position_rmse_m"]
    assert scores["identification_accuracy"] > 0.9
    assert scores["first_fix_frame"] < 150


@pytest.mark.slow
def test_the_command_prints_json_and_writes_plots(tmp_path: Path, capsys):
    code = evaluate.main(
        [
            "--yard",
            "mini",
            "--path",
            "inner",
            "--seed",
            "3",
            "--detector",
            "apriltag",
            "--render",
            "ideal",
            "--odom-hz",
            "50",
            "--json",
            "--out",
            str(tmp_path),
        ]
    )
    assert code == 0
    scores = json.loads(capsys.readouterr().out)
    for key in (
        "position_rmse_m",
        "heading_rmse_deg",
        "odometry_position_rmse_m",
        "odometry_heading_rmse_deg",
        "identification_accuracy",
        "frames",
        "nees_mean",
        "inside_99_share",
    ):
        assert math.isfinite(scores[key])
    assert scores["frames"] > 100
    assert (scores["render"], scores["odom_hz"]) == ("ideal", 50)
    assert scores["position_rmse_m"] < 0.2
    assert len(list(tmp_path.glob("*.png"))) == 2


def test_the_command_names_a_missing_path(capsys):
    assert evaluate.main(["--yard", "mini", "--path", "nowhere", "--seed", "1"]) == 2
    assert "nowhere" in capsys.readouterr().err


def _localized_run(yard, steps: int, seed: int):
    config = LocalizerConfig()
    localizer = Localizer.for_yard(yard, config)
    body = DiffDriveBody(yard, BodyParams(), np.array([1.0, 1.0, 0.0]), seed)
    renderer = CameraRenderer(yard, config.camera, RenderParams(), seed)
    return localizer, body, renderer


def _spin(localizer, body, renderer, steps: int):
    estimates = []
    for _ in range(steps):
        step = body.step(-3.0, 3.0, 0.1)  # turn on the spot, looking around
        localizer.on_odometry(step.odometry)
        estimates.append(localizer.on_image(renderer.render(body.pose)))
    return estimates


@pytest.mark.slow
def test_a_kidnapped_rover_recovers(mini):
    localizer, body, renderer = _localized_run(mini, 0, seed=11)
    _spin(localizer, body, renderer, 40)
    assert localizer.validation() == "localized"
    body.teleport(np.array([4.5, 6.0, 2.0]))  # no odometry of this move
    estimates = _spin(localizer, body, renderer, 120)
    final = estimates[-1]
    assert np.linalg.norm(final.pose[:2] - body.pose[:2]) < 0.15


def test_no_landmark_in_view_grows_the_covariance_and_asks_for_a_scan(mini):
    localizer, body, renderer = _localized_run(mini, 0, seed=12)
    _spin(localizer, body, renderer, 40)
    assert localizer.validation() == "localized"
    blank = np.full((480, 640, 3), 120, np.uint8)  # a covered lens
    traces = []
    for _ in range(150):
        step = body.step(6.0, 6.0, 0.1) if not body.collides(body.pose[:2]) else None
        localizer.on_odometry(step.odometry if step else body.step(0.0, 0.0, 0.1).odometry)
        estimate = localizer.on_image(blank)
        traces.append(float(np.trace(estimate.cov)))
    assert traces[-1] > traces[0]
    assert localizer.validation() == "scan"
