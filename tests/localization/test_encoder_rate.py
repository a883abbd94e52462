"""One drive, two encoder rates: the evaluation's 10 Hz and 50 Hz runs see the same world."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from localization.evaluate import Drive
from localization.localizer import Localizer, LocalizerConfig

FRAMES = 40


def _frames(yard, seed: int, odom_hz: int, render: str = "realistic"):
    config = LocalizerConfig()
    drive = Drive(yard, "lap", seed, config, render=render, odom_hz=odom_hz)
    return list(itertools.islice(drive.frames(), FRAMES))


def test_the_same_seed_drives_the_same_path_and_takes_the_same_frames_at_both_rates(mini):
    slow, fast = _frames(mini, 3, 10), _frames(mini, 3, 50)
    assert len(slow) == len(fast) == FRAMES
    detector = Localizer.for_yard(mini, LocalizerConfig()).detector
    sightings = 0
    for a, b in zip(slow, fast, strict=True):
        assert (len(a.readings), len(b.readings)) == (1, 5)
        assert a.time == b.time
        assert b.truth == pytest.approx(a.truth, abs=1e-9)
        assert np.array_equal(a.image, b.image)  # the camera's noise and light included
        seen_slow, seen_fast = detector.detect(a.image, None), detector.detect(b.image, None)
        assert seen_slow == seen_fast
        sightings += len(seen_slow)
        # the wheels turned the same over the frame, to the tick in flight
        tick = 2.0 * math.pi / 1440
        assert sum(r.left for r in b.readings) == pytest.approx(a.readings[0].left, abs=tick)
        assert sum(r.dt for r in b.readings) == pytest.approx(a.readings[0].dt)
    assert sightings > 0  # the comparison saw landmarks, not only empty frames


def test_a_drive_is_reproducible_from_its_seed_and_differs_between_seeds(mini):
    first, again, other = (_frames(mini, seed, 50, "ideal") for seed in (5, 5, 6))
    assert all(np.array_equal(a.image, b.image) for a, b in zip(first, again, strict=True))
    assert [f.truth.tolist() for f in first] == [f.truth.tolist() for f in again]
    assert first[-1].truth.tolist() != other[-1].truth.tolist()


def test_the_localizer_is_the_same_filter_whatever_the_encoder_rate(mini):
    """The same drive read at 10 Hz and at 50 Hz: the same estimate and covariance per frame.

    A 50 Hz reading is a few ticks; taken as a motion of its own, its rounding would count as
    driving and turning (process noise, the odometer that decides when to fuse a landmark again)
    and as a turn rate that blurs the picture.
    """
    localizers = {hz: Localizer.for_yard(mini, LocalizerConfig()) for hz in (10, 50)}
    drives = {hz: _frames(mini, 2, hz, "ideal") for hz in localizers}
    for slow, fast in zip(drives[10], drives[50], strict=True):
        estimates = []
        for hz, frame in ((10, slow), (50, fast)):
            for reading in frame.readings:
                localizers[hz].on_odometry(reading)
            estimates.append(localizers[hz].on_image(frame.image))
        assert estimates[1].pose == pytest.approx(estimates[0].pose, abs=1e-9)
        assert estimates[1].cov == pytest.approx(estimates[0].cov, rel=1e-9, abs=1e-12)
        assert estimates[1].status == estimates[0].status
    assert localizers[10].odometer == pytest.approx(localizers[50].odometer, abs=1e-12)
    # a frame between two steps is localized with the motion up to it
    localizer = localizers[50]
    localizer.on_odometry(drives[50][0].readings[0])
    assert localizer.pending[0] > 0
    localizer.on_image(drives[50][0].image)
    assert localizer.pending == [0.0, 0.0, 0.0]
