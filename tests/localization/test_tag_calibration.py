"""The calibration drive that the tags' own size bias (`FilterParams.tag_bias_std_px`) comes
from: the detector's tag ranges against the truth."""

from __future__ import annotations

import numpy as np
import pytest

from localization.tag_calibration import per_tag, sightings


def test_a_tags_own_size_error_is_told_apart_from_the_shared_one():
    # two tags seen at 10 to 40 px half sides: one reads 0.1 px small in every sighting, the
    # other 0.1 px large, on top of a 0.05 px error every sighting shares
    sizes = np.linspace(10.0, 40.0, 20)
    rows = []
    for index, own in ((0, -0.1), (1, 0.1)):
        for size in sizes:
            rows.append((index, 0, 138.0 / size, (0.05 + own) / size, size))
    result = per_tag(np.array(rows), ["tag-a", "tag-b"])
    assert result["shared_px"] == pytest.approx(0.05, abs=0.1)
    tags = result["tags"]
    assert tags["tag-b"]["mean_px"] - tags["tag-a"]["mean_px"] == pytest.approx(0.2)
    assert tags["tag-a"]["scatter_px"] == pytest.approx(0.0, abs=1e-9)


def test_the_detectors_tag_ranges_err_by_a_fraction_of_a_pixel_of_size(mini):
    # the start of a realistic drive: every tag the detector reports, its range against the
    # true camera's, with the true focal length taken out, is off by what a fraction of a
    # pixel on its half side gives (a quarter pixel; the detector claims 0.18 px: four of
    # its corners' 0.5)
    rows = sightings(mini, "lap", 1, frames=25)
    assert len(rows) >= 10
    size_error = rows[:, 3] * rows[:, 4]
    assert np.all(np.abs(size_error) < 4 * 0.25)
    assert np.median(np.abs(size_error)) < 0.25
