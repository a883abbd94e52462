"""The map fit that starts the filter: balls seen with the picture sharp, where there are."""

from __future__ import annotations

import numpy as np

from localization.camera import CameraModel
from localization.localizer import Localizer, LocalizerConfig
from localization.odometry import WheelOdometry, wheel_speeds_for
from localization.sim.render import CameraRenderer, RenderParams

POSE = np.array([0.75, 2.25, 0.5 * np.pi])  # red-2, magenta-1 and blue-1 in view


def _reading(turn_rate: float, config: LocalizerConfig, dt: float = 0.1) -> WheelOdometry:
    left, right = wheel_speeds_for(0.0, turn_rate, config.filter.geometry)
    return WheelOdometry(dt, left * dt, right * dt)


def _started(mini, *turn_rates: float) -> tuple[Localizer, list]:
    config = LocalizerConfig()
    image = CameraRenderer(mini, CameraModel(), RenderParams(), seed=1).render(POSE)
    localizer = Localizer.for_yard(mini, config)
    estimates = []
    for rate in turn_rates:
        localizer.on_odometry(_reading(rate, config))
        estimates.append(localizer.on_image(image))
    return localizer, estimates


def test_a_first_fix_from_a_smear_claims_what_the_smear_may_do(mini):
    # turning fast, every ball's outline reads small (0.3 to 1.3 px on the realistic render,
    # docs/localization.md round 10): a start from such sightings is as uncertain as a
    # landmark update of each is claimed, not as a sharp fit of them
    config = LocalizerConfig()
    _, (sharp,) = _started(mini, 0.0)
    localizer, (turning,) = _started(mini, 0.7)  # a smear of f 0.7 rad/s 30 ms = 12 px
    assert len({o.best for o in turning.observations}) == 3
    assert all(o.smear_px > config.matcher.first_fix_smear_px for o in turning.observations)
    assert turning.accepted and sharp.accepted  # a rover spinning to look around must start
    assert localizer.filter.position_std() < config.matcher.prior_std
    assert np.trace(turning.cov[:2, :2]) > 2.0 * np.trace(sharp.cov[:2, :2])
    assert np.linalg.norm(turning.pose[:2] - sharp.pose[:2]) < 0.01


def test_a_slow_turn_starts_the_filter_as_a_still_rover(mini):
    _, (sharp,) = _started(mini, 0.0)
    _, (slow,) = _started(mini, 0.1)  # 1.7 px of smear
    assert slow.accepted
    np.testing.assert_allclose(slow.cov, sharp.cov, rtol=1e-6, atol=1e-12)
