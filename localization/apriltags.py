"""The AprilTag detector: OpenCV's ArUco detector with the 36h11 dictionary, pose by PnP.

Each decoded tag whose id is on the map gives one observation with a certain identity. Its
centre comes from the tag's pose (IPPE for squares) in the camera frame; the range's standard
deviation grows with distance over the tag's apparent side.

The pixel errors of a sighting are those of its four corners, each off by `corner_sigma_px`
along each image axis, independently. The range goes as the square's apparent size: fitted to
four corners at a half diagonal d = side / sqrt(2) from the centre, the size's relative error
is sigma / (2 d) = sigma / (sqrt(2) side) (the mean side of the four edges gives the same). The
centre is the mean of the four corners, off by sigma / 2 along each axis.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import cv2
import numpy as np

from .camera import CameraModel
from .detection import Observation, observation_from_ray
from .yard import TagLandmark


@dataclass(frozen=True)
class TagDetectorParams:
    """ArUco detector settings and the pixel noise assumed for the covariance."""

    threshold_window_min: int = 5
    threshold_window_max: int = 25
    threshold_window_step: int = 10
    min_perimeter_rate: float = 0.02
    corner_refinement: bool = True
    # a real picture's corners, lit unevenly: the tags' apparent size scatters by 0.3 px on
    # the realistic render (docs/localization.md), which four corners of 0.45 px give (a
    # side's error is sigma / sqrt(2) of four corners' sigma)
    corner_sigma_px: float = 0.5
    # ArUco's corners sit about this far inside the black square's true edge, along each axis
    corner_offset_px: float = 0.25


class AprilTagDetector:
    """Detects the yard's AprilTags (family tag36h11) in BGR images."""

    def __init__(
        self, camera: CameraModel, tags: tuple[TagLandmark, ...], params: TagDetectorParams
    ) -> None:
        self.camera, self.params = camera, params
        self.tags = {tag.tag_id: tag for tag in tags}
        settings = cv2.aruco.DetectorParameters()
        settings.adaptiveThreshWinSizeMin = params.threshold_window_min
        settings.adaptiveThreshWinSizeMax = params.threshold_window_max
        settings.adaptiveThreshWinSizeStep = params.threshold_window_step
        settings.minMarkerPerimeterRate = params.min_perimeter_rate
        if params.corner_refinement:
            settings.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
        dictionary = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11)
        self._detector = cv2.aruco.ArucoDetector(dictionary, settings)
        self.last_timings: dict[str, float] = {}

    def detect(self, image: np.ndarray, pose_hint: np.ndarray | None) -> list[Observation]:
        """Tags seen in the BGR image (H, W, 3) uint8 as rover-frame observations."""
        t0 = time.perf_counter()
        gray = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
        corners, ids, _ = self._detector.detectMarkers(gray)
        t1 = time.perf_counter()
        observations = []
        for quad, tag_id in zip(corners, [] if ids is None else ids.ravel(), strict=False):
            tag = self.tags.get(int(tag_id))
            if tag is not None:
                observations.append(self._observe(quad.reshape(4, 2).astype(float) + 0.5, tag))
        self.last_timings = {"detect": t1 - t0, "pose": time.perf_counter() - t1}
        return observations

    def _observe(self, quad: np.ndarray, tag: TagLandmark) -> Observation:
        """One observation from the tag's corners (4, 2) [px, continuous]."""
        cam, half = self.camera, tag.size / 2.0
        centre = quad.mean(axis=0)
        outward = quad - centre
        quad = quad + outward / np.maximum(np.abs(outward), 1e-9) * self.params.corner_offset_px
        square = np.array([[-half, half, 0], [half, half, 0], [half, -half, 0], [-half, -half, 0]])
        _, _, tvec = cv2.solvePnP(
            square, quad, cam.matrix, cam.distortion, flags=cv2.SOLVEPNP_IPPE_SQUARE
        )
        centre_rover = cam.rotation @ tvec.ravel() + cam.position
        offset = centre_rover - cam.position
        distance = float(np.linalg.norm(offset))
        side_px = float(np.mean(np.linalg.norm(quad - np.roll(quad, 1, axis=0), axis=1)))
        # four corners' errors: the size is off by sigma / sqrt(2) of its side, the centre by
        # sigma / 2 (see the module docstring); no floor in metres (the tag's placement is the
        # filter's landmark_sigma)
        sigma = self.params.corner_sigma_px
        sigma_distance = distance * sigma / (math.sqrt(2.0) * max(side_px, 1.0))
        centre_px = quad.mean(axis=0)
        return observation_from_ray(
            cam,
            offset / distance,
            distance,
            sigma_distance,
            sigma / 2.0 / cam.focal_px,
            ((tag.id, 1.0),),
            "apriltag",
            (float(centre_px[0]), float(centre_px[1])),
            side_px / 2,
        )
