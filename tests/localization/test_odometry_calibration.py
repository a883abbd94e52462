"""The calibration drive that OdometryNoise's figures and their speed come from."""

from __future__ import annotations

import numpy as np
import pytest

from localization.odometry import OdometryNoise
from localization.odometry_calibration import main, noise_figures, windows


def test_the_odometry_drifts_less_per_metre_when_driven_slower(mini):
    slow = noise_figures(np.vstack([windows(mini, "lap", seed, 0.3) for seed in (1, 2)]))
    fast = noise_figures(np.vstack([windows(mini, "lap", seed, 0.6) for seed in (1, 2)]))
    assert slow["mean_speed_m_s"] < fast["mean_speed_m_s"]
    for key in ("along_m_per_sqrt_m", "heading_rad_per_sqrt_m"):
        assert slow[key] < fast[key]
        # variance per metre in proportion to the speed, as OdometryNoise scales it
        ratio = (slow[key] / fast[key]) ** 2
        speeds = slow["mean_speed_m_s"] / fast["mean_speed_m_s"]
        assert ratio == pytest.approx(speeds, rel=0.35)
    # and the filter's figures at the reference speed are no smaller than measured there
    noise = OdometryNoise()
    assert noise.distance_noise >= fast["along_m_per_sqrt_m"]
    assert noise.turn_noise_per_metre >= 0.9 * fast["heading_rad_per_sqrt_m"]


def test_too_few_windows_is_a_clear_error():
    with pytest.raises(ValueError, match="too few windows"):
        noise_figures(np.zeros((3, 3)))


def test_the_command_prints_one_json_object(capsys):
    assert main(["--yards", "mini", "--speeds", "0.5", "--seeds", "1", "--json"]) == 0
    out = capsys.readouterr().out
    assert '"odometry_noise"' in out and out.count("\n") == 1
