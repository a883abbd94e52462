"""The coloured-ball detector: a coarse circle search for regions, then a fine fit in each.

Stage 1 (regions): a Hough circle search on the chroma of an image shrunk `coarse_scale`
times proposes regions; where a pose estimate exists, the yard's balls projected into the image
are regions too; overlapping regions merge. Stage 2 (fine fit, per region at full resolution):
the saturated blob (Otsu threshold on saturation, which shading leaves alone) gives edge
points, and a least-squares circle through the points near the proposed circle gives centre
and radius to a fraction of a pixel.
Stage 3 (identity): the hue-saturation histogram inside the circle against each ball's colour
model gives candidate identities and certainties; bearing from the centre's pixel and the camera
model, range from the ball's diameter and its apparent radius. With `coarse_scale` 1 stage 1
searches the full-resolution image: the single-stage reference the benchmark compares with.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import cv2
import numpy as np

from .camera import CameraModel
from .colour import HistogramParams, certainties, model_histogram, observed_histogram, similarities
from .detection import Observation, observation_from_ray
from .geometry import world_to_rover_3d
from .yard import SphereLandmark

Rect = tuple[int, int, int, int]  # x0, y0, x1, y1 [px], half-open


@dataclass(frozen=True)
class SphereDetectorParams:
    """Tuning of the ball detector (pixels are full-resolution unless said otherwise)."""

    coarse_scale: int = 4
    hough_param1: float = 200.0
    hough_param2: float = 9.0
    max_radius_px: float = 120.0
    roi_margin: float = 1.5  # region half-size as a multiple of the radius, plus roi_pad
    roi_pad: int = 5
    use_projection: bool = True
    saturation_min: int = 100
    value_min: int = 45
    min_radius_px: float = 2.5
    edge_offset_px: float = 0.7  # blob boundary pixels lie this far inside the true edge
    # a ball's radius scatters by 0.15 to 0.17 px between frames on the realistic render
    # (docs/localization.md); what lasts (a ball's light, what lies behind it, up to 0.4 px
    # for tens of frames) is the filter's, a state per landmark (FilterParams)
    radius_sigma_px: float = 0.2
    min_coverage: float = 0.45  # of the outline seen; see SphereDetector._refine
    occlusion_sigma: float = 0.3  # radius std added per radius per unit of outline unseen
    bearing_sigma_px: float = 0.5
    histogram: HistogramParams = field(default_factory=HistogramParams)
    sharpness: float = 4.0
    similarity_floor: float = 0.1
    max_candidates: int = 3


def _fit_circle(points: np.ndarray) -> tuple[float, float, float] | None:
    """Least-squares (Kasa) circle through points (N, 2): centre x, y and radius [px]."""
    if len(points) < 6:
        return None
    a = np.column_stack([2.0 * points, np.ones(len(points))])
    b = (points * points).sum(axis=1)
    try:  # the normal equations of a 3-parameter fit: much cheaper than lstsq
        cx, cy, c = np.linalg.solve(a.T @ a, a.T @ b)
    except np.linalg.LinAlgError:
        return None
    r2 = c + cx * cx + cy * cy
    return (float(cx), float(cy), math.sqrt(r2)) if r2 > 0 else None


def shrink(image: np.ndarray, scale: int) -> np.ndarray:
    """The image shrunk `scale` times by box averaging.

    Halving with bilinear interpolation averages 2 x 2 blocks exactly and is several times
    faster than INTER_AREA, so powers of two go by repeated halving.
    """
    while scale > 1 and scale % 2 == 0:
        h, w = image.shape[:2]
        image = cv2.resize(image, (w // 2, h // 2), interpolation=cv2.INTER_LINEAR)
        scale //= 2
    if scale > 1:
        h, w = image.shape[:2]
        image = cv2.resize(image, (w // scale, h // scale), interpolation=cv2.INTER_AREA)
    return image


def chroma(image: np.ndarray) -> np.ndarray:
    """max(B, G, R) - min(B, G, R) (H, W) uint8: high on coloured balls, low on grey scenery.

    Unlike HSV saturation it does not blow up the noise of dark pixels.
    """
    b, g, r = cv2.split(image)
    return cv2.subtract(cv2.max(cv2.max(b, g), r), cv2.min(cv2.min(b, g), r))


def merge_rects(rects: list[Rect]) -> list[Rect]:
    """Union overlapping rectangles until none overlap."""
    merged = list(rects)
    changed = True
    while changed:
        changed = False
        for i in range(len(merged)):
            for j in range(i + 1, len(merged)):
                a, b = merged[i], merged[j]
                if a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]:
                    merged[i] = (min(a[0], b[0]), min(a[1], b[1]), max(a[2], b[2]), max(a[3], b[3]))
                    del merged[j]
                    changed = True
                    break
            if changed:
                break
    return merged


class SphereDetector:
    """Detects the yard's balls in BGR images; see the module docstring."""

    def __init__(
        self, camera: CameraModel, balls: tuple[SphereLandmark, ...], params: SphereDetectorParams
    ) -> None:
        self.camera, self.balls, self.params = camera, balls, params
        self._models = np.array([model_histogram(b.color, params.histogram) for b in balls])
        self._ball_points = np.array([[b.x, b.y, b.z] for b in balls]).reshape(-1, 3)
        self.last_timings: dict[str, float] = {}
        self.last_regions: list[Rect] = []

    def coarse_circles(self, image: np.ndarray) -> list[tuple[float, float, float]]:
        """Stage 1: circles (x, y, r) [full-res px, continuous] from the shrunk chroma."""
        p = self.params
        scale = p.coarse_scale
        small = shrink(image, scale)
        circles = cv2.HoughCircles(
            chroma(small),
            cv2.HOUGH_GRADIENT,
            dp=1,
            minDist=max(2.0, 8.0 / scale),
            param1=p.hough_param1,
            param2=p.hough_param2 * (4.0 / scale) ** 0.5,
            minRadius=max(1, round(p.min_radius_px / scale)),
            maxRadius=max(2, round(p.max_radius_px / scale)),
        )
        if circles is None:
            return []
        return [
            (float(x + 0.5) * scale, float(y + 0.5) * scale, float(r) * scale)
            for x, y, r in circles[0]
        ]

    def projected_regions(self, pose: np.ndarray) -> list[Rect]:
        """Regions around the yard's balls as seen from the estimated pose (3,)."""
        cam, p = self.camera, self.params
        if not len(self.balls):
            return []
        rover = world_to_rover_3d(pose, self._ball_points)
        uv, depth = cam.rover_to_pixel(rover)
        distance = np.linalg.norm(rover - cam.position, axis=1)
        rects = []
        for i, ball in enumerate(self.balls):
            if depth[i] < 0.2:
                continue
            r = float(cam.sphere_radius_px(distance[i], ball.diameter))
            half = r * p.roi_margin + p.roi_pad + 0.05 * distance[i] * cam.focal_px / 10.0
            rects.append(self._rect(uv[i, 0], uv[i, 1], half))
        return [r for r in rects if r[0] < r[2] and r[1] < r[3]]

    def _rect(self, x: float, y: float, half: float) -> Rect:
        cam = self.camera
        return (
            max(0, int(x - half)),
            max(0, int(y - half)),
            min(cam.width, math.ceil(x + half)),
            min(cam.height, math.ceil(y + half)),
        )

    def detect(self, image: np.ndarray, pose_hint: np.ndarray | None) -> list[Observation]:
        """Balls seen in the BGR image (H, W, 3) uint8, as rover-frame observations."""
        p = self.params
        t0 = time.perf_counter()
        coarse = self.coarse_circles(image)
        rects = [self._rect(x, y, r * p.roi_margin + p.roi_pad) for x, y, r in coarse]
        if pose_hint is not None and p.use_projection:
            rects += self.projected_regions(pose_hint)
        regions = merge_rects(rects)
        t1 = time.perf_counter()
        circles = []
        for rect in regions:
            circles += self._fine_fit(image, rect, coarse)
        t2 = time.perf_counter()
        observations = [obs for c in circles if (obs := self._identify(*c)) is not None]
        t3 = time.perf_counter()
        self.last_regions = regions
        self.last_timings = {"regions": t1 - t0, "fine_fit": t2 - t1, "identify": t3 - t2}
        return observations

    def _fine_fit(
        self, image: np.ndarray, rect: Rect, coarse: list[tuple[float, float, float]]
    ) -> list[tuple[float, float, float, float, np.ndarray, np.ndarray, Rect]]:
        """Circles (x, y, r, coverage) in one region, each with the region's HSV and mask."""
        p, cam = self.params, self.camera
        x0, y0, x1, y1 = rect
        hsv = cv2.cvtColor(image[y0:y1, x0:x1], cv2.COLOR_BGR2HSV)
        saturation = hsv[:, :, 1]
        otsu, _ = cv2.threshold(saturation, 0, 255, cv2.THRESH_BINARY | cv2.THRESH_OTSU)
        # dark pixels have meaningless saturation (noise over a small value): leave them out
        low = (0, int(max(otsu, p.saturation_min)) + 1, p.value_min)
        mask = cv2.inRange(hsv, low, (180, 255, 255))
        contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
        found = []
        for contour in contours:
            if len(contour) < 8:
                continue
            points = contour[:, 0, :].astype(float) + 0.5 + (x0, y0)
            inner = (
                (points[:, 0] > 1.0)
                & (points[:, 0] < cam.width - 1.0)
                & (points[:, 1] > 1.0)
                & (points[:, 1] < cam.height - 1.0)
            )
            points = points[inner]
            (ex, ey), er = cv2.minEnclosingCircle(contour)
            guess = (ex + 0.5 + x0, ey + 0.5 + y0, er)
            for cx, cy, cr in coarse:
                if math.hypot(cx - guess[0], cy - guess[1]) < guess[2] + 2:
                    guess = (cx, cy, cr)
                    break
            circle = self._refine(points, guess)
            if circle is not None and circle[2] >= p.min_radius_px and circle[3] >= p.min_coverage:
                found.append((*circle, hsv, mask, rect))
        return found

    def _refine(
        self, points: np.ndarray, guess: tuple[float, float, float]
    ) -> tuple[float, float, float, float] | None:
        """Circle (x, y, r) through the edge points near the guess, and its coverage.

        Coverage is the fraction of the circle's outline backed by edge points (an 8-connected
        digital circle has about 4 sqrt(2) r of them): low for a ball cut by an obstacle or
        the frame, whose fit is then less trustworthy.
        """
        cx, cy, r = guess
        inliers = points
        for tolerance in (max(3.0, 0.3 * r), 1.5, 1.0):
            gap = np.abs(np.hypot(points[:, 0] - cx, points[:, 1] - cy) - r)
            inliers = points[gap < tolerance]
            fit = _fit_circle(inliers)
            if fit is None:
                return None
            cx, cy, r = fit
        coverage = min(1.0, len(inliers) / (4.0 * math.sqrt(2.0) * max(r, 1.0)))
        return cx, cy, r + self.params.edge_offset_px, coverage

    def _identify(
        self,
        x: float,
        y: float,
        r: float,
        coverage: float,
        hsv: np.ndarray,
        mask: np.ndarray,
        rect: Rect,
    ) -> Observation | None:
        p, cam = self.params, self.camera
        inside = np.zeros_like(mask)
        cv2.circle(
            inside,
            (round(x - 0.5 - rect[0]), round(y - 0.5 - rect[1])),
            max(1, int(r * 0.75)),
            255,
            -1,
        )
        histogram = observed_histogram(hsv, cv2.bitwise_and(inside, mask), p.histogram)
        weights = certainties(
            similarities(histogram, self._models),
            p.sharpness,
            p.similarity_floor,
            p.max_candidates,
        )
        order = [i for i in np.argsort(-weights, kind="stable") if weights[i] > 0]
        if not order:
            return None
        diameter = self.balls[order[0]].diameter
        order = [i for i in order if abs(self.balls[i].diameter - diameter) < 0.1 * diameter]
        total = float(sum(weights[i] for i in order))
        candidates = tuple((self.balls[i].id, float(weights[i]) / total) for i in order)
        ray = cam.pixel_to_ray(np.array([[x, y]]))[0]
        distance = float(
            cam.sphere_distance(cam.undistorted_radius_px(np.array([x, y]), r), diameter)
        )
        sigma_px = p.radius_sigma_px + p.occlusion_sigma * (1.0 - coverage) * r
        # no floor in metres: a size in pixels has none; the ball's placement is the filter's
        # landmark_sigma
        sigma_distance = distance * sigma_px / r
        return observation_from_ray(
            cam,
            ray,
            distance,
            sigma_distance,
            p.bearing_sigma_px / cam.focal_px,
            candidates,
            "sphere",
            (x, y),
            r,
        )
