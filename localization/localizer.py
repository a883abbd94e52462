"""The localizer: camera frames and wheel odometry in, pose with covariance and a verdict out.

Feed it odometry readings as they come (`on_odometry(WheelOdometry)`: wheel angle increments
over dt, from real encoders or the simulator) and camera frames (`on_image(bgr)`: any BGR uint8
image from the configured camera); readings are propagated in steps of ODOMETRY_STEP_S (and
up to each frame), so the encoders' rate does not change the filter. Each frame runs
detection, memory update, map matching and the Kalman correction and returns an Estimate;
`validation()` says "localized" or "scan".

Each sighting is fused once, in the frame it was seen. The remembered (odometry-propagated)
sightings only help to tell which landmark a new one is: while the filter is lost, a map fit of
at least `min_landmarks_unprimed` of them starts it (of balls seen with the picture sharp if
there are enough, see `_map_fit`); once it knows its pose, every new sighting
whose identity the map fit (or, alone, the gate) settles is one range-bearing update, so a
single landmark in view corrects the pose.
All tuning is one JSON document (`LocalizerConfig`, see `load_config`); the whole state saves
and loads with `to_dict` / `from_dict`.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from .apriltags import AprilTagDetector, TagDetectorParams
from .camera import CameraModel
from .detection import Detector, Observation
from .jsonconf import ConfigError, dataclass_from_dict, dataclass_to_dict, read_json_file
from .kalman import LENS, STATE, FilterParams, PoseFilter
from .matching import Match, Matcher, MatcherParams, pose_covariance, rigid_fit
from .memory import Entry, LandmarkMemory, MemoryParams
from .odometry import OdometryNoise, WheelOdometry, body_motion
from .spheres import SphereDetector, SphereDetectorParams
from .yard import Landmark, SphereLandmark, TagLandmark, Yard, yard_from_dict

DETECTORS = ("spheres", "apriltag")
# odometry is propagated in steps of at least this long (the camera's frame interval): the
# encoders' information is their count, and a 50 Hz reading of a few ticks would add nothing
# but its rounding, which counts as driving and turning (process noise, the odometer) and as
# a turn rate that blurs the picture; summed, the same drive is the same filter at any rate
ODOMETRY_STEP_S = 0.1
_TIE = 1e-9  # [m] or [deg]: sums of the same ticks that differ by their rounding are equal


@dataclass(frozen=True)
class LocalizerConfig:
    """Everything tunable, as one JSON document (every field optional)."""

    camera: CameraModel = field(default_factory=CameraModel)
    detector: str = "spheres"
    spheres: SphereDetectorParams = field(default_factory=SphereDetectorParams)
    apriltags: TagDetectorParams = field(default_factory=TagDetectorParams)
    odometry: OdometryNoise = field(default_factory=OdometryNoise)  # memory's and filter's
    memory: MemoryParams = field(default_factory=MemoryParams)
    matcher: MatcherParams = field(default_factory=MatcherParams)
    filter: FilterParams = field(default_factory=FilterParams)

    def __post_init__(self) -> None:
        if self.detector not in DETECTORS:
            raise ValueError(f"detector: expected one of {', '.join(DETECTORS)}")


def load_config(path: str | os.PathLike[str]) -> LocalizerConfig:
    """A LocalizerConfig from a JSON file; errors name the file and the field."""
    return config_from_dict(read_json_file(path), os.fspath(path))


def config_from_dict(data: Any, source: str = "<config>") -> LocalizerConfig:
    try:
        return dataclass_from_dict(LocalizerConfig, data, source)
    except ConfigError:
        raise
    except ValueError as error:
        raise ConfigError(source, "", str(error)) from error


@dataclass(frozen=True)
class Estimate:
    """The localizer's answer after a frame."""

    pose: np.ndarray  # (3,) [m, m, rad]
    cov: np.ndarray  # (3, 3)
    status: str  # "localized" or "scan"
    observations: tuple[Observation, ...]
    match: Match | None
    accepted: bool
    timings: dict[str, float]


class Localizer:
    """Visual landmark localization of one rover (see the module docstring)."""

    def __init__(
        self, landmarks: tuple[Landmark, ...], config: LocalizerConfig, yard_doc: Any = None
    ) -> None:
        self.config = config
        self.landmarks = landmarks
        self._yard_doc = yard_doc
        spheres = tuple(lm for lm in landmarks if isinstance(lm, SphereLandmark))
        tags = tuple(lm for lm in landmarks if isinstance(lm, TagLandmark))
        self.detector: Detector
        if config.detector == "spheres":
            self.detector = SphereDetector(config.camera, spheres, config.spheres)
            mapped: tuple[Landmark, ...] = spheres
        else:
            self.detector = AprilTagDetector(config.camera, tags, config.apriltags)
            mapped = tags
        self.matcher = Matcher({lm.id: (lm.x, lm.y) for lm in mapped}, config.matcher)
        self._mapped = {lm.id: np.array([lm.x, lm.y]) for lm in mapped}
        self._camera_xy = np.array([config.camera.x, config.camera.y])
        # the same camera with its k1 a step off, to see what the lens's error does where
        self._lens_step = 1e-3
        self._bent_camera = replace(config.camera, k1=config.camera.k1 + self._lens_step)
        self.memory = LandmarkMemory(config.memory, config.odometry)
        # each landmark's own size bias is a state of the filter (see FilterParams), a ball's
        # edge or a tag's corners as the detector puts them under that landmark's light
        filter_params = config.filter
        if config.detector == "apriltag":
            filter_params = replace(
                filter_params, landmark_bias_std_px=filter_params.tag_bias_std_px
            )
        own = mapped if filter_params.landmark_bias_std_px > 0 else ()
        self._bias_index = {lm.id: STATE + i for i, lm in enumerate(own)}
        self.filter = PoseFilter(filter_params, config.odometry, len(own))
        self.turn_rate = 0.0  # of the latest odometry step [rad/s]
        self.pending = [0.0, 0.0, 0.0]  # readings not yet propagated: dt [s], left, right [rad]
        self.odometer = [0.0, 0.0]  # distance driven [m] and angle turned [rad], both unsigned
        self.last_fused: dict[str, list[float]] = {}  # landmark -> odometer at its last update

    @classmethod
    def for_yard(cls, yard: Yard, config: LocalizerConfig) -> Localizer:
        return cls(yard.landmarks, config, yard.to_dict())

    def on_odometry(self, reading: WheelOdometry) -> None:
        """Take one odometry reading; propagate once ODOMETRY_STEP_S of them have come."""
        self.pending = [
            self.pending[0] + reading.dt,
            self.pending[1] + reading.left,
            self.pending[2] + reading.right,
        ]
        if self.pending[0] >= ODOMETRY_STEP_S - 1e-9:
            self._propagate()

    def _propagate(self) -> None:
        """Move the filter and the landmark memory by the pending readings, as one."""
        dt, left, right = self.pending
        self.pending = [0.0, 0.0, 0.0]
        distance, turn = body_motion(left, right, self.config.filter.geometry)
        # the memory moves with the turn the filter believes, its wheels' drift included
        self.memory.propagate(distance, self.filter.true_turn(distance, turn), dt)
        self.filter.predict(distance, turn, dt)
        self.odometer = [self.odometer[0] + abs(distance), self.odometer[1] + abs(turn)]
        self.turn_rate = abs(turn) / dt if dt > 0 else 0.0

    def on_image(self, image: np.ndarray) -> Estimate:
        """Detect, remember, match and correct with one BGR frame (H, W, 3) uint8."""
        if self.pending[0] > 0:
            self._propagate()  # a frame between steps: the motion up to it
        t0 = time.perf_counter()
        hint = self.filter.x if self.filter.validation() == "localized" else None
        smear = self._smear_px()
        observations = [replace(o, smear_px=smear) for o in self.detector.detect(image, hint)]
        t1 = time.perf_counter()
        self.memory.add(observations)
        t2 = time.perf_counter()
        match = None
        if observations:
            match = self._map_fit()
        t3 = time.perf_counter()
        fresh = [e.observation for e in self.memory.entries if e.fresh]
        accepted = self._correct(match, fresh)
        t4 = time.perf_counter()
        timings = {f"detect.{k}": v for k, v in self.detector.last_timings.items()}
        timings.update({"detect": t1 - t0, "memory": t2 - t1, "match": t3 - t2, "filter": t4 - t3})
        return Estimate(
            self.filter.x.copy(),
            self.filter.p.copy(),
            self.filter.validation(),
            tuple(observations),
            match,
            accepted,
            timings,
        )

    def _primed(self) -> bool:
        return self.filter.position_std() <= self.config.matcher.prior_std

    def _smeared(self, obs: Observation) -> bool:
        """Was this sighting taken while the picture smeared by more than a first fix takes?

        Turning fast, a ball's outline reads small in every sighting (0.3 to 1.3 px, the same
        sign on every drive measured: docs/localization.md, round 10). As a landmark update such
        a sighting is one of many and claimed poor (`_noise`), but three of them are a whole
        first fix, which the filter then holds for tens of frames. The tags' corners under a
        smear were not measured, so their sightings are never held back.
        """
        return obs.kind == "sphere" and obs.smear_px > self.config.matcher.first_fix_smear_px

    def _fit(self, entries: list[Entry]) -> Match | None:
        return self.matcher.match(
            [e.observation for e in entries],
            (self.filter.x, self.filter.p),
            [e.fresh for e in entries],
        )

    def _map_fit(self) -> Match | None:
        """This frame's map fit. One that would start the filter takes the sightings seen with
        the picture sharp when there are enough of them for a start; where there are not (a
        rover spinning on the spot to look around must start somewhere), it takes all, and
        `_correct` claims the smeared ones as poor as a landmark update of them is."""
        count = self.config.matcher.max_observations
        if self._primed():
            return self._fit(self.memory.best(count))
        sharp = self._fit(
            [e for e in self.memory.entries if not self._smeared(e.observation)][:count]
        )
        if (
            sharp is not None
            and len(sharp.identities) >= self.config.matcher.min_landmarks_unprimed
        ):
            return sharp
        return self._fit(self.memory.best(count))

    def _correct(self, match: Match | None, fresh: list[Observation]) -> bool:
        """Fuse this frame's sightings (see the module docstring); True if any was."""
        range_jac, own = (None, None) if match is None else self._fit_jacobian(match)
        if not self._primed():
            if match is None:
                return False
            # a two-landmark fit may be a same-coloured twin pair: it never restarts the filter
            strong = len(match.identities) >= self.config.matcher.min_landmarks_unprimed
            cov = match.cov
            if any(self._smeared(o) for o in match.observations):
                # a start from a smear: its sightings as uncertain as a landmark update of them
                # is claimed (the smear's term of `_noise`), not as a sharp fit of them is
                cov = pose_covariance(
                    match.pose,
                    np.array([o.position for o in match.observations]),
                    np.array([self._noise(o) for o in match.observations]),
                    self.config.matcher.map_sigma,
                )
            return self.filter.correct(match.pose, cov, strong, range_jac, own)
        identities: dict[int, str] = {}
        if match is not None:
            nis = self.filter.pose_nis(match.pose, match.cov, range_jac, own)
            if nis <= self.config.filter.gate_chi2:
                identities = {
                    id(o): n for o, n in zip(match.observations, match.identities, strict=True)
                }
                self.filter.rejected = []
            elif self.filter.correct(match.pose, match.cov, True, range_jac, own):
                return True  # a run of disagreeing fits: the rover was moved, start again
        fused = False
        for obs in fresh:
            name = identities.get(id(obs)) or self._associate(obs)
            if name is None or not self._view_changed(name, obs):
                continue
            if self.filter.correct_landmark(*self._as_landmark(obs, name)):
                self.last_fused[name] = list(self.odometer)
                fused = True
        return fused

    def _fit_jacobian(
        self, match: Match, step: float = 1e-3
    ) -> tuple[np.ndarray, dict[int, np.ndarray]]:
        """How a map fit's pose moves with the calibration errors in the state.

        Returns (3, 5) for the shared errors (the mount's yaw, dx, dy, the range scale, the
        size bias) and, per fitted landmark with a size bias of its own, its state index and
        (3,) column. Each sighting is moved as the filter's measurement model says those
        errors move it (`kalman.landmark_model`): turned by the mount's yaw about the camera,
        shifted by its offset, its range stretched by 1 + k + b / r about the camera (and by
        b_i / r for landmark i's own bias, that sighting alone); the fit is repeated for each
        and the difference taken per unit. A camera turned by a degree turns the fitted
        heading by a degree, so a fit measures the heading and the mount's yaw together, not
        the heading alone; a fit of three far balls whose own edges put each one a few
        percent long is as far off as those biases say, and the filter knows which.
        """
        points = np.array([o.position for o in match.observations])
        mapped = np.array([self._mapped[n] for n in match.identities])
        weights = 1.0 / np.array([np.trace(o.covariance) for o in match.observations])
        sizes = np.array([o.radius_px for o in match.observations])
        per_px = np.where(sizes > 0, 1.0 / np.maximum(sizes, 1e-9), 0.0)
        offsets = points - self._camera_xy
        turned = offsets @ np.array([[1.0, -step], [step, 1.0]])  # R(-step) applied to rows
        stretched = [
            points,
            self._camera_xy + turned,
            points - [step, 0.0],
            points - [0.0, step],
            points + step * offsets,
            points + step * per_px[:, None] * offsets,
        ]
        lens = np.array([self._lens(o) for o in match.observations])
        bent = 1.0 + step * lens[:, :1]
        angle = step * lens[:, 1:]
        turned_by_lens = bent * (offsets + angle * np.column_stack([-offsets[:, 1], offsets[:, 0]]))
        stretched.append(self._camera_xy + turned_by_lens)
        indices = [self._bias_index.get(n) for n in match.identities]
        owners = [i for i, index in enumerate(indices) if index is not None and per_px[i] > 0]
        for i in owners:
            alone = points.copy()
            alone[i] += step * per_px[i] * offsets[i]
            stretched.append(alone)
        moved = np.stack(stretched)
        rot, shift = rigid_fit(moved, np.broadcast_to(mapped, moved.shape), weights)
        poses = np.column_stack([shift, np.arctan2(rot[:, 1, 0], rot[:, 0, 0])])
        # a fit of sightings moved by the errors e reports the pose x + J e
        change = poses[1:] - poses[0]
        change[:, 2] = (change[:, 2] + math.pi) % (2 * math.pi) - math.pi
        columns = change / step
        own = {LENS: columns[5]}
        own.update({int(indices[i]): columns[6 + k] for k, i in enumerate(owners)})  # type: ignore[arg-type]
        return columns[:5].T, own

    def _view_changed(self, name: str, obs: Observation) -> bool:
        """Has the rover moved or turned enough since this landmark's last update?

        Moved: by `refuse_distance`, or by `refuse_range_fraction` of the landmark's range if
        that is more; a landmark 10 m away looks the same from 10 cm further on (its light,
        what hides part of it, where its edge falls), so its errors are the same too.
        """
        last = self.last_fused.get(name)
        if last is None:
            return True
        p = self.config.filter
        distance = float(np.linalg.norm(obs.position - self._camera_xy))
        # the encoders' ticks make the angle turned a multiple of a small one, and 2.5 degrees
        # is one: a turn of exactly the threshold must not be decided by the rounding of sums
        return (
            self.odometer[0] - last[0]
            >= max(p.refuse_distance, p.refuse_range_fraction * distance) - _TIE
            or math.degrees(self.odometer[1] - last[1]) >= p.refuse_turn_deg - _TIE
        )

    def _noise(self, obs: Observation) -> np.ndarray:
        """A sighting's covariance with the map's and the motion blur's errors beside it.

        A smear of s pixels while turning moves the apparent size of a blob by about
        `blur_size_px_per_px` s pixels (a tag's by `tag_blur_size_px_per_px` s: the smear
        runs along two of its edges and spreads the other two evenly) and its centre by
        `blur_bearing_px_per_px` s, so the range may be off by range c s / r and the bearing
        by c' s pixels (c, c' measured with the detectors on blurred renders, see
        FilterParams).
        """
        cam, p = self.config.camera, self.config.filter
        cov = obs.covariance + p.landmark_sigma**2 * np.eye(2)
        smear = obs.smear_px
        if smear > 0 and obs.radius_px > 0:
            offset = obs.position - self._camera_xy
            distance = float(np.linalg.norm(offset))
            along = offset / max(distance, 1e-9)
            across = np.array([-along[1], along[0]])
            size_per_px = (
                p.tag_blur_size_px_per_px if obs.kind == "apriltag" else p.blur_size_px_per_px
            )
            var_range = (distance * size_per_px * smear / obs.radius_px) ** 2
            var_across = (distance * p.blur_bearing_px_per_px * smear / cam.focal_px) ** 2
            cov = cov + var_range * np.outer(along, along) + var_across * np.outer(across, across)
        return cov

    def _smear_px(self) -> float:
        """How far the picture smears sideways while turning at the odometry's rate [px], over
        the exposure the localizer assumes (`CameraModel.exposure_s`)."""
        cam = self.config.camera
        return cam.focal_px * self.turn_rate * cam.exposure_s

    def _lens(self, obs: Observation) -> tuple[float, float]:
        """How a sighting's range (relative) and bearing [rad] move per unit of the lens's k1
        error, from its pixel: the detector undid the calibration's k1 there; had the lens's
        been higher by the step, the true direction and size would be those the bent camera
        gives for the same pixel, and the sighting is off from them by the difference."""
        if obs.radius_px <= 0:
            return (0.0, 0.0)
        pixel = np.array([obs.pixel], dtype=float)
        nominal, bent = self.config.camera, self._bent_camera
        rays = np.vstack([nominal.pixel_to_ray(pixel), bent.pixel_to_ray(pixel)])
        bearing = float(np.arctan2(rays[0, 1], rays[0, 0]) - np.arctan2(rays[1, 1], rays[1, 0]))
        size = nominal.undistorted_radius_px(pixel[0], obs.radius_px)
        true_size = bent.undistorted_radius_px(pixel[0], obs.radius_px)
        # a range from a size goes as 1 / size: the sighting's range is true_size / size of it
        return ((true_size / size - 1.0) / self._lens_step, bearing / self._lens_step)

    def _associate(self, obs: Observation) -> str | None:
        """The one candidate identity of a lone sighting that passes the gate, if just one does."""
        passing = [
            name
            for name, _ in obs.candidates
            if name in self._mapped
            and self.filter.landmark_nis(*self._as_landmark(obs, name))
            <= self.config.filter.landmark_gate_chi2
        ]
        return passing[0] if len(passing) == 1 else None

    def _as_landmark(
        self, obs: Observation, name: str
    ) -> tuple[
        np.ndarray, np.ndarray, np.ndarray, np.ndarray, float, int | None, tuple[float, float]
    ]:
        """A sighting of the mapped landmark `name` as the filter's landmark update and its
        gate both take it."""
        return (
            obs.position,
            self._noise(obs),
            self._mapped[name],
            self._camera_xy,
            obs.radius_px,
            self._bias_index.get(name),
            self._lens(obs),
        )

    def validation(self) -> str:
        return self.filter.validation()

    def to_dict(self) -> dict[str, Any]:
        """Configuration, map and state as one JSON-ready document."""
        if self._yard_doc is None:
            raise ValueError("to_dict needs a localizer built from a yard (Localizer.for_yard)")
        return {
            "config": dataclass_to_dict(self.config),
            "yard": self._yard_doc,
            "memory": self.memory.to_dict(),
            "filter": self.filter.to_dict(),
            "odometer": list(self.odometer),
            "turn_rate": self.turn_rate,
            "pending_odometry": self.pending,
            "last_fused": self.last_fused,
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any], source: str = "<localizer>") -> Localizer:
        yard = yard_from_dict(data["yard"], f"{source}: yard")
        localizer = cls.for_yard(yard, config_from_dict(data["config"], source))
        localizer.memory = LandmarkMemory.from_dict(data["memory"], source)
        localizer.filter = PoseFilter.from_dict(data["filter"], source, len(localizer._bias_index))
        localizer.odometer = [float(v) for v in data["odometer"]]
        localizer.turn_rate = float(data["turn_rate"])
        pending = data.get("pending_odometry", [0.0, 0.0, 0.0])
        localizer.pending = [float(v) for v in pending]
        localizer.last_fused = {
            str(k): [float(v) for v in item] for k, item in data["last_fused"].items()
        }
        return localizer
