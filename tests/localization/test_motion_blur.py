"""The motion blur's term of a sighting's covariance: what a smear does to a tag's size."""

from __future__ import annotations

from dataclasses import replace

import cv2
import numpy as np

from localization.camera import CameraModel
from localization.localizer import Localizer, LocalizerConfig
from localization.sim.realism import blur_kernel
from localization.sim.render import CameraRenderer, RenderParams

# each with one tag in view at 1.5 to 2.5 m (half sides of 19 to 27 px)
POSES = ([4.4, 3.36, -0.13], [3.68, 5.01, 0.14], [1.87, 5.98, 0.99])
SMEAR_PX = 6.0


def _blur_std_px(localizer: Localizer, obs) -> float:
    """The claimed error of the sighting's apparent size from its smear alone [px]."""
    sharp = localizer._noise(replace(obs, smear_px=0.0))
    offset = obs.position - localizer._camera_xy
    distance = float(np.linalg.norm(offset))
    along = offset / distance
    variance = along @ (localizer._noise(obs) - sharp) @ along
    return float(np.sqrt(variance)) * obs.radius_px / distance


def test_a_tag_in_a_smear_is_claimed_by_what_a_smear_does_to_a_tag(mini):
    # a sideways smear runs along a tag's level edges and spreads its upright ones evenly
    # about where they were, so its size moves far less than a ball's outline does
    # (docs/localization.md, round 11): the claim is the tags' own, not the balls'
    localizer = Localizer.for_yard(mini, LocalizerConfig(detector="apriltag"))
    renderer = CameraRenderer(mini, CameraModel(), RenderParams(), seed=1)
    for pose in POSES:
        image = renderer.render(np.array(pose))
        smeared = cv2.filter2D(image, -1, blur_kernel(SMEAR_PX), borderType=cv2.BORDER_REFLECT)
        (sharp,) = localizer.detector.detect(image, None)
        (seen,) = localizer.detector.detect(smeared, None)
        assert seen.best == sharp.best
        seen = replace(seen, smear_px=SMEAR_PX)
        claimed = _blur_std_px(localizer, seen)
        assert abs(seen.radius_px - sharp.radius_px) <= claimed
        assert claimed < 0.75 * _blur_std_px(localizer, replace(seen, kind="sphere"))
