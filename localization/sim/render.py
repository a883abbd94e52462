"""Noisy camera images of a yard from a pose: walls, obstacles, shaded balls and AprilTags.

Drawn with the painter's algorithm (far to near) in perspective through the rover's
CameraModel, so balls are cut by the frame's edges and hidden in part by obstacles and by each
other; a landmark behind a wall is not drawn. The scene is drawn undistorted on a canvas a
little larger than the image and then bent by the lens (the model's k1, k2). Then a random
per-frame exposure gain, Gaussian pixel noise and a blur. Colours come from the yard's colour
models, which are not perfectly distinct (red, orange and magenta are close). With `realistic`
the camera, the light and the motion differ from the model given (`sim.realism`).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field, replace
from typing import Any

import cv2
import numpy as np

from ..camera import CameraModel
from ..geometry import world_to_rover_3d
from ..jsonconf import dataclass_from_dict, dataclass_to_dict
from ..yard import SphereLandmark, TagLandmark, Yard
from .realism import (
    RealismParams,
    blur_kernel,
    colour_cast,
    draw_scene,
    illumination,
    light_direction,
)

_NEAR = 0.05  # near clipping plane [m]
_SUBPIXEL = 4  # fixed-point bits for cv2 polygon drawing
_NOISE_FRAMES, _NOISE_MARGIN = 3, 16
_CANVAS_MARGIN = 0.08  # of the image's size on each side, for the lens to bend in


@dataclass(frozen=True)
class RenderParams:
    """Image degradations and scene colours (BGR)."""

    noise_std: float = 4.0
    blur_sigma: float = 0.7
    gain_std: float = 0.04
    wall_height: float = 1.2
    ambient: float = 0.45
    floor_bgr: tuple[int, int, int] = (112, 128, 146)
    wall_bgr: tuple[int, int, int] = (178, 182, 184)
    ceiling_bgr: tuple[int, int, int] = (64, 64, 66)
    rock_bgr: tuple[int, int, int] = (88, 98, 112)
    realistic: bool = False  # see sim.realism: what the localizer is not told
    realism: RealismParams = field(default_factory=RealismParams)


def _hsv_to_bgr(hsv: tuple[float, float, float]) -> np.ndarray:
    pixel = np.array([[hsv]], dtype=np.uint8)
    return cv2.cvtColor(pixel, cv2.COLOR_HSV2BGR)[0, 0].astype(np.float32)


def _clip_near(points: np.ndarray) -> np.ndarray:
    """Clip a polygon (N, 3) in the optical frame to depth >= _NEAR (Sutherland-Hodgman)."""
    out = []
    for i in range(len(points)):
        a, b = points[i], points[(i + 1) % len(points)]
        a_in, b_in = a[2] >= _NEAR, b[2] >= _NEAR
        if a_in:
            out.append(a)
        if a_in != b_in:
            t = (_NEAR - a[2]) / (b[2] - a[2])
            out.append(a + t * (b - a))
    return np.array(out).reshape(-1, 3)


class CameraRenderer:
    """Renders BGR uint8 images (height, width, 3) of a yard seen by a camera on a rover.

    `render(pose)` draws the view of the camera mounted per `camera` on a rover at pose
    (x, y, heading) [m, m, rad]. The random state is the only state; it round-trips via
    to_dict/from_dict.
    """

    def __init__(self, yard: Yard, camera: CameraModel, params: RenderParams, seed: int) -> None:
        self.yard, self.camera, self.params = yard, camera, params
        self.seed = seed
        self.rng = np.random.default_rng(seed)
        self.frames = 0  # rendered so far: the clock of the light's drift
        self.last_pose: np.ndarray | None = None
        self.scene = draw_scene(camera, params.realism, seed) if params.realistic else None
        self.true_camera = camera if self.scene is None else self.scene.camera
        self._view, self._lens_map = self._canvas(self.true_camera)
        self._walls = _wall_segments(yard)
        self._noise = self._noise_bank(seed)
        self._tags = {tag.id: self._tag_texture(tag) for tag in yard.tags()}
        self._colors = {s.id: _hsv_to_bgr(s.color.hsv) for s in yard.spheres()}
        self._faces = self._static_faces()
        # every face's corners in one array, so a frame moves them all at once
        self._face_corners = np.concatenate([corners for corners, _, _ in self._faces]).reshape(
            -1, 3
        )
        self._face_ends = np.cumsum([len(corners) for corners, _, _ in self._faces])
        self._face_middles = [corners.mean(axis=0) for corners, _, _ in self._faces]
        self._backdrop: np.ndarray | None = None

    def _canvas(
        self, true: CameraModel
    ) -> tuple[CameraModel, tuple[np.ndarray, np.ndarray] | None]:
        """The undistorted camera to draw with, and the lens's remap from it (or None)."""
        if true.k1 == 0.0 and true.k2 == 0.0:
            return replace(true, fx=true.focal_px, fy=float(true.matrix[1, 1])), None
        k = true.matrix
        mx, my = round(_CANVAS_MARGIN * true.width), round(_CANVAS_MARGIN * true.height)
        view = replace(
            true,
            width=true.width + 2 * mx,
            height=true.height + 2 * my,
            fx=float(k[0, 0]),
            fy=float(k[1, 1]),
            cx=float(k[0, 2]) + mx,
            cy=float(k[1, 2]) + my,
            k1=0.0,
            k2=0.0,
        )
        ys, xs = np.mgrid[0 : true.height, 0 : true.width].astype(float)
        seen = np.column_stack(
            [((xs + 0.5).ravel() - k[0, 2]) / k[0, 0], ((ys + 0.5).ravel() - k[1, 2]) / k[1, 1]]
        )
        straight = true.undistort(seen)
        map_x = (straight[:, 0] * k[0, 0] + view.cx - 0.5).reshape(true.height, true.width)
        map_y = (straight[:, 1] * k[1, 1] + view.cy - 0.5).reshape(true.height, true.width)
        return view, (map_x.astype(np.float32), map_y.astype(np.float32))

    def _noise_bank(self, seed: int) -> np.ndarray:
        """A few frames of pixel noise, cropped at random offsets per frame (fast, seeded)."""
        cam, margin = self.camera, _NOISE_MARGIN
        shape = (_NOISE_FRAMES, cam.height + margin, cam.width + margin, 3)
        bank = np.random.default_rng([seed, 7]).standard_normal(shape, dtype=np.float32)
        return bank * np.float32(self.params.noise_std)

    def _tag_texture(self, tag: TagLandmark) -> np.ndarray:
        dictionary = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11)
        marker = cv2.aruco.generateImageMarker(dictionary, tag.tag_id, 80)
        return cv2.copyMakeBorder(marker, 10, 10, 10, 10, cv2.BORDER_CONSTANT, value=255)

    def _static_faces(self) -> list[tuple[np.ndarray, np.ndarray, bool]]:
        """Wall and obstacle faces: (corners (N, 3) [m], BGR, is_wall)."""
        p, faces = self.params, []
        for wall in self.yard.walls:
            for (x0, y0), (x1, y1) in itertools.pairwise(wall):
                length = math.hypot(x1 - x0, y1 - y0)
                pieces = max(1, math.ceil(length / 1.0))  # short pieces sort better
                for k in range(pieces):
                    a0, a1 = k / pieces, (k + 1) / pieces
                    xa, ya = x0 + a0 * (x1 - x0), y0 + a0 * (y1 - y0)
                    xb, yb = x0 + a1 * (x1 - x0), y0 + a1 * (y1 - y0)
                    quad = np.array(
                        [[xa, ya, 0], [xb, yb, 0], [xb, yb, p.wall_height], [xa, ya, p.wall_height]]
                    )
                    faces.append((quad, np.array(p.wall_bgr, np.float32), True))
        for obstacle in self.yard.obstacles:
            ring = (*obstacle.polygon, obstacle.polygon[0])
            h = obstacle.height
            for i, ((x0, y0), (x1, y1)) in enumerate(itertools.pairwise(ring)):
                shade = 0.7 + 0.3 * ((i * 37) % 10) / 10.0
                quad = np.array([[x0, y0, 0], [x1, y1, 0], [x1, y1, h], [x0, y0, h]])
                faces.append((quad, np.array(p.rock_bgr, np.float32) * shade, False))
            top = np.array([[x, y, h] for x, y in obstacle.polygon])
            faces.append((top, np.array(p.rock_bgr, np.float32) * 1.1, False))
        return faces

    def render(self, pose: np.ndarray) -> np.ndarray:
        """The noisy BGR image (H, W, 3) uint8 seen from rover pose (3,) [m, m, rad]."""
        cam, p = self._view, self.params
        time = self.frames * p.realism.frame_interval_s
        image = self._background()
        to_optical = cam.rotation  # rover = R optical  ->  optical = rover @ R
        items: list[tuple[float, Any]] = []
        moved = (world_to_rover_3d(pose, self._face_corners) - cam.position) @ to_optical
        for (_, bgr, is_wall), optical, middle in zip(
            self._faces, np.split(moved, self._face_ends[:-1]), self._face_middles, strict=True
        ):
            distance = float(np.linalg.norm(optical.mean(axis=0)))
            if self.scene is not None:
                bgr = bgr * illumination(self.scene, p.realism, middle[0], middle[1], time)
            items.append((distance + (1000.0 if is_wall else 0.0), ("face", optical, bgr)))
        camera_xy = rover_to_world_xy(pose, cam.position[:2])
        for landmark in self.yard.landmarks:
            centre = world_to_rover_3d(pose, [[landmark.x, landmark.y, landmark.z]])
            optical = (centre[0] - cam.position) @ to_optical
            if optical[2] > _NEAR and not _behind_wall(self._walls, camera_xy, landmark):
                items.append((float(np.linalg.norm(optical)), ("landmark", optical, landmark)))
        for _, (kind, optical, thing) in sorted(items, key=lambda item: -item[0]):
            if kind == "face":
                self._draw_face(image, optical, thing)
            elif isinstance(thing, SphereLandmark):
                self._draw_sphere(image, optical, thing, time)
            else:
                self._draw_tag(image, pose, thing, time)
        if self._lens_map is not None:
            image = cv2.remap(image, *self._lens_map, cv2.INTER_LINEAR)
        if self.scene is not None:
            image = self._expose(image, pose)
        self.frames += 1
        self.last_pose = np.asarray(pose, dtype=float).copy()
        return self._degrade(image)

    def _expose(self, image: np.ndarray, pose: np.ndarray) -> np.ndarray:
        """The colour cast and the smear of turning during the exposure."""
        assert self.scene is not None
        realism = self.params.realism
        image *= colour_cast(self.scene, realism, self.frames * realism.frame_interval_s)
        if self.last_pose is not None:
            turned = abs(float(pose[2] - self.last_pose[2] + math.pi) % (2 * math.pi) - math.pi)
            length = self.true_camera.focal_px * turned * realism.exposure_s
            kernel = blur_kernel(length / realism.frame_interval_s)
            if kernel is not None:
                image = cv2.filter2D(image, -1, kernel, borderType=cv2.BORDER_REFLECT)
        return image

    def _background(self) -> np.ndarray:
        """Ceiling above the horizon and floor below it, (H, W, 3) float32 (a fresh copy)."""
        if self._backdrop is None:
            self._backdrop = self._draw_background()
        return self._backdrop.copy()

    def _draw_background(self) -> np.ndarray:
        cam, p = self._view, self.params
        image = np.empty((cam.height, cam.width, 3), np.float32)
        # the camera tilted down by p sees the horizon p above the image centre
        horizon = cam.matrix[1, 2] + cam.focal_px * math.tan(math.radians(cam.pitch_deg))
        row = int(np.clip(round(horizon), 0, cam.height))
        image[:row] = p.ceiling_bgr
        image[row:] = p.floor_bgr
        return image

    def _project(self, optical: np.ndarray) -> np.ndarray:
        k = self._view.matrix
        return np.column_stack(
            [
                k[0, 0] * optical[:, 0] / optical[:, 2] + k[0, 2],
                k[1, 1] * optical[:, 1] / optical[:, 2] + k[1, 2],
            ]
        )

    def _draw_face(self, image: np.ndarray, optical: np.ndarray, bgr: np.ndarray) -> None:
        clipped = _clip_near(optical)
        if len(clipped) < 3:
            return
        uv = self._project(clipped)
        if np.abs(uv).max() > 1e5:
            return
        points = np.round(uv * (1 << _SUBPIXEL)).astype(np.int32)
        cv2.fillPoly(image, [points], [float(c) for c in bgr], cv2.LINE_AA, _SUBPIXEL)

    def _draw_sphere(
        self, image: np.ndarray, optical: np.ndarray, ball: SphereLandmark, time: float
    ) -> None:
        cam, p = self._view, self.params
        distance = float(np.linalg.norm(optical))
        radius = float(cam.sphere_radius_px(distance, ball.diameter))
        centre = self._project(optical[None, :])[0]
        x0, x1 = math.floor(centre[0] - radius - 1), math.ceil(centre[0] + radius + 2)
        y0, y1 = math.floor(centre[1] - radius - 1), math.ceil(centre[1] + radius + 2)
        x0c, x1c, y0c, y1c = max(x0, 0), min(x1, cam.width), max(y0, 0), min(y1, cam.height)
        if x0c >= x1c or y0c >= y1c:
            return
        ys, xs = np.mgrid[y0c:y1c, x0c:x1c].astype(np.float32)
        dx, dy = (xs + 0.5 - centre[0]) / radius, (ys + 0.5 - centre[1]) / radius
        rho2 = dx * dx + dy * dy
        coverage = np.clip((1.0 - np.sqrt(rho2)) * radius + 0.5, 0.0, 1.0)
        nz = np.sqrt(np.clip(1.0 - rho2, 0.0, 1.0))
        # light from above and slightly left, in optical axes (y down)
        lx, ly, lz = (-0.35, -0.75, 0.55)
        light = 1.0
        if self.scene is not None:
            lx, ly, lz = light_direction(time, p.realism.light_period_s)
            light = illumination(self.scene, p.realism, ball.x, ball.y, time)
        lambert = np.clip(lx * dx + ly * dy + lz * nz, 0.0, 1.0)
        shade = (p.ambient + (1.0 - p.ambient) * lambert) * light
        colour = self._colors[ball.id][None, None, :] * shade[:, :, None]
        patch = image[y0c:y1c, x0c:x1c]
        alpha = coverage[:, :, None]
        patch[:] = patch * (1.0 - alpha) + colour * alpha

    def _draw_tag(self, image: np.ndarray, pose: np.ndarray, tag: TagLandmark, time: float) -> None:
        cam = self._view
        facing = math.radians(tag.facing_deg)
        normal = np.array([math.cos(facing), math.sin(facing), 0.0])
        right = np.cross(-normal, [0.0, 0.0, 1.0])
        up = np.array([0.0, 0.0, 1.0])
        half = tag.size * 0.5 * 100.0 / 80.0  # the white margin around the black square
        centre = np.array([tag.x, tag.y, tag.z])
        corners = np.array(
            [
                centre - right * half + up * half,
                centre + right * half + up * half,
                centre + right * half - up * half,
                centre - right * half - up * half,
            ]
        )
        rover = world_to_rover_3d(pose, corners)
        optical = (rover - cam.position) @ cam.rotation
        c, s = math.cos(pose[2]), math.sin(pose[2])
        camera_world = np.array(
            [pose[0] + c * cam.x - s * cam.y, pose[1] + s * cam.x + c * cam.y, cam.z]
        )
        if optical[:, 2].min() < 0.1 or np.dot(normal, camera_world - centre) <= 0:
            return
        uv = self._project(optical).astype(np.float32)
        x0, y0 = np.floor(uv.min(axis=0)).astype(int)
        x1, y1 = np.ceil(uv.max(axis=0)).astype(int) + 1
        x0c, y0c, x1c, y1c = max(x0, 0), max(y0, 0), min(x1, cam.width), min(y1, cam.height)
        if x0c >= x1c or y0c >= y1c or (x1 - x0) > 4 * cam.width:
            return
        texture = self._tags[tag.id]
        size = texture.shape[0]
        # warpPerspective puts pixel centres at integers; uv has pixel edges at integers
        source = np.array([[0, 0], [size, 0], [size, size], [0, size]], np.float32) - 0.5
        homography = cv2.getPerspectiveTransform(
            source, uv - np.array([x0c + 0.5, y0c + 0.5], np.float32)
        )
        shape = (x1c - x0c, y1c - y0c)
        warped = cv2.warpPerspective(texture, homography, shape, flags=cv2.INTER_LINEAR)
        mask = cv2.warpPerspective(np.full_like(texture, 255), homography, shape)
        lit = 0.75 + 0.25 * abs(float(np.dot(normal, [math.cos(pose[2]), math.sin(pose[2]), 0])))
        if self.scene is not None:
            lit *= illumination(self.scene, self.params.realism, tag.x, tag.y, time)
        alpha = (mask.astype(np.float32) / 255.0)[:, :, None]
        patch = image[y0c:y1c, x0c:x1c]
        patch[:] = patch * (1.0 - alpha) + (warped.astype(np.float32) * lit)[:, :, None] * alpha

    def _degrade(self, image: np.ndarray) -> np.ndarray:
        p, cam = self.params, self.camera
        gain = 1.0 + p.gain_std * float(self.rng.standard_normal())
        k, dy, dx = (
            int(v) for v in self.rng.integers(0, [_NOISE_FRAMES, _NOISE_MARGIN, _NOISE_MARGIN])
        )
        noise = self._noise[k, dy : dy + cam.height, dx : dx + cam.width]
        noisy = cv2.scaleAdd(image, gain, noise)
        if p.blur_sigma > 0:
            noisy = cv2.GaussianBlur(noisy, (0, 0), p.blur_sigma)
        return cv2.convertScaleAbs(noisy)

    def to_dict(self) -> dict[str, Any]:
        return {
            "camera": dataclass_to_dict(self.camera),
            "params": dataclass_to_dict(self.params),
            "seed": self.seed,
            "rng": self.rng.bit_generator.state,
            "frames": self.frames,
            "last_pose": None if self.last_pose is None else [float(v) for v in self.last_pose],
        }

    @classmethod
    def from_dict(
        cls, yard: Yard, data: dict[str, Any], source: str = "<renderer>"
    ) -> CameraRenderer:
        renderer = cls(
            yard,
            dataclass_from_dict(CameraModel, data["camera"], source, "camera"),
            dataclass_from_dict(RenderParams, data["params"], source, "params"),
            int(data["seed"]),
        )
        renderer.rng.bit_generator.state = data["rng"]
        renderer.frames = int(data.get("frames", 0))
        last = data.get("last_pose")
        renderer.last_pose = None if last is None else np.array(last, dtype=float)
        return renderer


def rover_to_world_xy(pose: np.ndarray, point: np.ndarray) -> np.ndarray:
    """A rover-frame floor point (2,) in the yard frame."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    return np.array([pose[0] + c * point[0] - s * point[1], pose[1] + s * point[0] + c * point[1]])


def _wall_segments(yard: Yard) -> np.ndarray:
    """The walls' segments (M, 4) as x0, y0, x1, y1 [m]."""
    edges = [(*a, *b) for wall in yard.walls for a, b in itertools.pairwise(wall)]
    return np.array(edges, dtype=float).reshape(-1, 4)


def _behind_wall(
    walls: np.ndarray, eye: np.ndarray, landmark: SphereLandmark | TagLandmark
) -> bool:
    """Does a wall cross the sight line from the camera (2,) to the landmark (walls are tall)?

    The line stops 3 cm short of the landmark, so a tag on a wall is not hidden by its own wall.
    """
    target = np.array([landmark.x, landmark.y])
    gap = target - eye
    length = float(np.linalg.norm(gap))
    if length < 0.05 or not len(walls):
        return False
    end = eye + gap * (1.0 - 0.03 / length)
    p, r = eye, end - eye
    q, s = walls[:, :2], walls[:, 2:] - walls[:, :2]
    cross = r[0] * s[:, 1] - r[1] * s[:, 0]
    qp = q - p
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (qp[:, 0] * s[:, 1] - qp[:, 1] * s[:, 0]) / cross
        u = (qp[:, 0] * r[1] - qp[:, 1] * r[0]) / cross
    hit = (np.abs(cross) > 1e-12) & (t >= 0) & (t <= 1) & (u >= 0) & (u <= 1)
    return bool(hit.any())
