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
