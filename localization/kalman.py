"""Extended Kalman filter over the pose and the camera's calibration errors.

State s = (x, y, theta, mount_yaw, mount_dx, mount_dy, range_scale, size_bias, turn_per_metre,
lens_k1) [m, m, rad, rad, m, m, 1, px, rad / m, 1]: the rover's pose (heading counter-clockwise
from east), how far the camera truly sits from where its calibration says (yaw about the
vertical, offset on the floor plane), how the ranges the detectors give are off (a scale
error, the focal length's, and a bias of the apparent size in pixels, where the detector puts
a blob's or a tag's edge under this lens, blur and light), so that a range seen at size r px is (1 +
range_scale + size_bias / r) times the true one. None of them is told to the localizer: each
starts at zero with the stated uncertainty of the calibration; the mount stays constant, the
range errors wander slowly with the distance driven (the light changes across a yard). Keeping
them in the state is what stops the filter from claiming a pose more exact than the calibration
it rests on: these errors repeat in every sighting, and fused as independent noise they would
average away in the filter's covariance but not in its estimate (a yaw error of the mount and
one of the rover look the same to every bearing; a range scale looks like the rover being
nearer or farther). The next is the odometry's own systematic error: wheels whose effective
radii differ by a fraction e turn the rover by e / (2 half_track) radians per metre that the
encoders do not see (Borenstein's "unequal wheel diameters"); as noise it would grow as the
square root of the distance where it truly grows in proportion, so it is a constant of the
state too, and a long stretch without landmarks is predicted with the drift the filter has
learned. The last of all is the lens: how far the true radial distortion k1 is from the
calibration's. It bends every sighting by an amount set by where in the image it falls (a
sighting near the side edge is turned and its size changed most, one at the centre not at
all), the same every time a landmark crosses the same part of the image: a constant of the
camera, so a state, not the white noise per sighting it was (`CameraModel.bearing_error_px`,
`range_error_rel`). Each sighting brings its own sensitivity to it (`lens`, from its pixel).

Motion, per odometry reading of `distance` [m] and `turn` [rad] (`odometry.integrate_pose`,
midpoint heading; the dissertation's eq. 5.19 has sin and cos swapped as it measures azimuth
from north, and r / 2d where r / (2 d) is meant), the turn corrected by turn_per_metre times
the distance, with the shared `OdometryNoise` as the
process noise: Q = G diag(var distance, var turn) G^T grows with the distance and the angle
(the distance's share in proportion to the speed, as the ground's slip does), not with the
number of readings.

Measurements:
- one landmark at map position m seen at rover-frame point z (the detector's answer through
  the nominal camera c) at apparent size r px, with lens sensitivities (g_r, g_a):
  h(s) = c + (1 + k + b / r) (1 + g_r k1) R(g_a k1) R(-yaw) (R(-theta) (m - p) - c - delta)
  (`landmark_model`);
- a full pose fitted by the matcher (H = [I 0]), used while the filter is lost.
Each is gated on its innovation covariance S = H P H^T + R. A pose fit rejected by the gate is
remembered; `reset_after` of them in a row that agree with one another mean the rover was moved
without odometry ("kidnapped"), and the filter restarts from the latest.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .geometry import wrap_angle
from .jsonconf import dataclass_from_dict, dataclass_to_dict
from .odometry import OdometryNoise, WheelGeometry, integrate_pose, pose_jacobians

STATE = 10  # x, y, theta, mount yaw, mount dx, mount dy, range scale, size bias, turn per
# metre, lens k1
TURN_BIAS = 8  # the index of the odometry's turn per metre driven [rad / m]
LENS = 9  # the index of the lens's radial distortion error (k1, normalized image units)


@dataclass(frozen=True)
class FilterParams:
    geometry: WheelGeometry = field(default_factory=WheelGeometry)
    initial_std: tuple[float, float, float] = (100.0, 100.0, 3.2)  # [m, m, rad]
    mount_yaw_std_deg: float = 1.0  # how well the camera's yaw is calibrated [deg]
    # and its position on the floor plane, per axis [m]: a camera placed to within a
    # centimetre (the length of the offset) is off by 1 / sqrt(2) cm along each axis
    mount_offset_std: float = 0.007
    # how well the ranges' scale is known: a checkerboard calibration's focal length is good
    # to a few tenths of a percent
    range_scale_std: float = 0.005
    size_bias_std_px: float = 0.5  # and where a detector puts an edge [px]
    # the light changes across a yard and with it where the edges fall: the shared size bias
    # wanders as a random walk per metre driven; a focal length does not (0: its scale is a
    # constant of the camera)
    range_scale_walk: float = 0.0  # [1 / sqrt(m)]
    size_bias_walk_px: float = 0.05  # [px / sqrt(m)]
    # how well the two wheels' effective radii are known relative to each other: a tyre's
    # radius under load and its wear, about half a percent; with the half track this is the
    # prior of the turn per metre the encoders do not see
    wheel_ratio_std: float = 0.005
    # how well the lens's radial distortion k1 is known: the calibration's stated residual, a
    # pixel at the side edge of the image (what `CameraModel.bearing_error_px` said as noise),
    # is 0.01 of k1 there (f x r^2 = 554 px x 0.58 x 0.33 per unit of k1)
    lens_k1_std: float = 0.01
    # where a detector puts one landmark's edge, beside the shared size bias: its own light and
    # what lies behind it, the same in every sighting of it from about the same place. Against
    # the truth on the realistic render (docs/localization.md) the balls' mean apparent-size
    # errors spread by 0.1 to 0.3 px from ball to ball while consecutive sightings of one ball
    # differ by 0.03 to 0.2 px: a state per landmark, not white noise. It changes as the view
    # does: a Gauss-Markov process over the distance driven.
    landmark_bias_std_px: float = 0.25  # [px]
    landmark_bias_length: float = 5.0  # [m] driven
    # the same for a tag's corners: where the corner refinement puts them depends on the
    # tag's own pattern beside each corner (its id), its light and the blur, the same in every
    # sighting of it from about the same place; measured per tag against the truth
    # (`tag_calibration`, docs/localization.md round 8). The localizer uses this for the
    # landmarks' own biases when its detector is the tags' (0: tags have none)
    tag_bias_std_px: float = 0.1  # [px]
    # where the map puts a landmark, as noise of each sighting of it [m]: the shipped yards'
    # files are the map the renderer draws, so this is only a landmark's placement (a ball on
    # its stand, a tag on its post, about 5 mm); a real survey's error repeats in every
    # sighting of the landmark and would belong in the state, not here
    landmark_sigma: float = 0.005
    # motion blur while turning at omega smears a landmark by s = f omega exposure pixels;
    # measured with the detectors on the realistic render (docs/localization.md), a
    # sighting's apparent size moves by up to 0.07 px and its centre by up to 0.04 px per
    # pixel of smear: these are twice that
    blur_size_px_per_px: float = 0.15
    blur_bearing_px_per_px: float = 0.08
    # a tag's size under the same smear, measured on the tags alone (docs/localization.md,
    # round 11): a sideways smear spreads the square's upright edges evenly about where they
    # were and runs along its level ones, so its corners barely move; its apparent half side
    # moves by 0.03 to 0.06 px per pixel of the localizer's estimated smear (rms, bias
    # included) up to 14 px, and by 0.1 px per px at 20 px on tags seen close. This is twice
    # the former, as for the balls, which is the latter
    tag_blur_size_px_per_px: float = 0.1
    gate_chi2: float = 16.27  # a pose fit: 3 dof, 99.9 %
    landmark_gate_chi2: float = 13.82  # one landmark: 2 dof, 99.9 %
    # a landmark is fused again only once the view has changed this much since its last
    # update: the same view repeats the same errors (calibration, lighting), not new ones
    refuse_distance: float = 0.1  # [m] driven
    refuse_range_fraction: float = 0.05  # or this fraction of the landmark's range, if more
    refuse_turn_deg: float = 2.5  # [deg] turned
    reset_after: int = 6
    localized_position_std: float = 0.15  # [m]
    localized_heading_std: float = 0.09  # [rad]


def _rot(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s], [s, c]])


def _drot(angle: float) -> np.ndarray:
    """d R(angle) / d angle."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[-s, -c], [c, -s]])


def landmark_model(
    s: np.ndarray,
    landmark: np.ndarray,
    camera_xy: np.ndarray,
    size_px: float = 0.0,
    bias_index: int | None = None,
    lens: tuple[float, float] = (0.0, 0.0),
) -> tuple[np.ndarray, np.ndarray]:
    """Predicted rover-frame point (2,) of a landmark (2,) and its Jacobian H (2, len(s)).

    `size_px` is the sighting's apparent radius (a ball's, half a tag's side) [px]; 0 if
    unknown, when the size bias does not apply. `bias_index` is where the state holds this
    landmark's own size bias (added to the shared one), None if it has none. `lens` is how
    the sighting's range (relative) and bearing [rad] move per unit of the lens's k1 error,
    from where it falls in the image (`Localizer._lens`).
    """
    p, theta, yaw, delta = s[:2], float(s[2]), float(s[3]), s[4:6]
    per_px = 1.0 / size_px if size_px > 0 else 0.0
    bias = float(s[7]) + (float(s[bias_index]) if bias_index is not None else 0.0)
    scale = 1.0 + float(s[6]) + bias * per_px
    k1 = float(s[LENS])
    bend = (1.0 + lens[0] * k1) * _rot(lens[1] * k1)  # what the lens's error does to it
    gap = np.asarray(landmark, dtype=float) - p
    q = _rot(-theta) @ gap  # the landmark in the rover's true frame
    u = q - camera_xy - delta  # from the true camera
    back = bend @ _rot(-yaw)
    seen = _rot(-yaw) @ u  # from the camera, in its frame
    h = camera_xy + scale * bend @ seen
    jac = np.zeros((2, len(s)))
    jac[:, 0:2] = -scale * back @ _rot(-theta)
    jac[:, 2] = scale * back @ (-_drot(-theta) @ gap)
    jac[:, 3] = -scale * bend @ _drot(-yaw) @ u
    jac[:, 4:6] = -scale * back
    jac[:, 6] = bend @ seen
    jac[:, 7] = bend @ seen * per_px
    turned = np.array([-seen[1], seen[0]])
    jac[:, LENS] = (
        scale * _rot(lens[1] * k1) @ (lens[0] * seen + (1.0 + lens[0] * k1) * lens[1] * turned)
    )
    if bias_index is not None:
        jac[:, bias_index] = bend @ seen * per_px
    return h, jac


def predict(
    s: np.ndarray,
    cov: np.ndarray,
    distance: float,
    turn: float,
    noise: OdometryNoise,
    drift: np.ndarray | None = None,
    landmark_bias: tuple[float, float] | None = None,
    dt: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """EKF prediction: (s, cov) after the rover moved `distance` [m] turning by `turn` [rad]
    in `dt` [s] (the process noise's speed, see `OdometryNoise`).

    `turn` is what the encoders say; the state's turn per metre is added to it.
    `drift` (len(s),) is the variance per metre of the random walk of each state (zero for the
    pose, whose noise is the odometry's). `landmark_bias` (std [px], length [m]): the states
    after the first STATE are the landmarks' own size biases, Gauss-Markov over the distance
    driven (each decays by exp(-|distance| / length) and is refilled to keep its std).
    """
    n = len(s)
    true_turn = turn + float(s[TURN_BIAS]) * distance
    f3, g3 = pose_jacobians(s, distance, true_turn)
    f = np.eye(n)
    f[:3, :3] = f3
    f[:3, TURN_BIAS] = g3[:, 1] * distance
    g = np.zeros((n, 2))
    g[:3] = g3
    new = s.copy()
    new[:3] = integrate_pose(s[:3], distance, true_turn)
    refill = 0.0
    if landmark_bias is not None and n > STATE:
        std, length = landmark_bias
        keep = math.exp(-abs(distance) / length) if length > 0 else 1.0
        f[STATE:, STATE:] *= keep
        new[STATE:] *= keep
        refill = std * std * (1.0 - keep * keep)
    new_cov = f @ cov @ f.T + g @ noise.covariance(distance, turn, dt) @ g.T
    if drift is not None:
        new_cov[np.diag_indices(len(drift))] += drift * abs(distance)
    if refill:
        new_cov[np.arange(STATE, n), np.arange(STATE, n)] += refill
    return new, new_cov


def innovation(x: np.ndarray, z: np.ndarray) -> np.ndarray:
    """z - x (3,) of two poses with the heading difference wrapped."""
    y = np.asarray(z, dtype=float) - x
    y[2] = wrap_angle(float(y[2]))
    return y


def update(
    s: np.ndarray, cov: np.ndarray, y: np.ndarray, h: np.ndarray, r: np.ndarray
) -> tuple[np.ndarray, np.ndarray, float]:
    """EKF update with innovation y, Jacobian h and measurement covariance r.

    Returns the new (s, cov) and the innovation's squared Mahalanobis distance in S = H P H^T + R.
    """
    innovation_cov = h @ cov @ h.T + r
    gain = np.linalg.solve(innovation_cov, h @ cov).T
    nis = float(y @ np.linalg.solve(innovation_cov, y))
    new = s + gain @ y
    new[2] = wrap_angle(float(new[2]))
    i_k = np.eye(len(s)) - gain @ h
    new_cov = i_k @ cov @ i_k.T + gain @ r @ gain.T  # Joseph form: symmetric positive
    return new, 0.5 * (new_cov + new_cov.T), nis


_POSE_H = np.hstack([np.eye(3), np.zeros((3, STATE - 3))])


def _pose_jacobian(
    range_jac: np.ndarray | None,
    size: int = STATE,
    own: dict[int, np.ndarray] | None = None,
) -> np.ndarray:
    """H (3, size) of a pose fit: the pose, and the calibration errors the fit saw through.

    `range_jac` is (3, 2) for the range errors alone (range scale, size bias) or (3, 5) for
    the mount's too (yaw, dx, dy, then the range errors). `own` maps the index of any other
    state the fit saw through to its (3,) column: the lens's k1, and a fitted landmark's own
    size bias (states after STATE), which stretches that landmark's range alone, in the fit as
    in its later sightings, so the fit is a measurement of it too and a later sighting of that
    landmark is not taken as news.
    """
    h = np.zeros((3, size))
    h[:, :STATE] = _POSE_H
    if range_jac is not None:
        h[:, 8 - range_jac.shape[1] : 8] = range_jac
    for index, column in (own or {}).items():
        h[:, index] = column
    return h


class PoseFilter:
    """The filter's state and its rules: predict, correct with gating and kidnap recovery.

    `x` (3,) and `p` (3, 3) are the pose and its covariance; `state` and `cov` the whole.
    `landmarks` is how many landmarks have a size bias of their own (states STATE onwards,
    in the order the caller numbers them).
    """

    def __init__(
        self, params: FilterParams, noise: OdometryNoise | None = None, landmarks: int = 0
    ) -> None:
        self.params = params
        self.noise = noise or OdometryNoise()
        self.size = STATE + landmarks
        self.state = np.zeros(self.size)
        self.cov = np.zeros((self.size, self.size))
        self.restart(np.zeros(3), np.diag(np.square(params.initial_std)))
        self.rejected: list[list[float]] = []  # the recent run of rejected pose fits
        self.drift = np.zeros(STATE)
        self.drift[6:8] = [params.range_scale_walk**2, params.size_bias_walk_px**2]

    def restart(self, pose: np.ndarray, pose_cov: np.ndarray) -> None:
        """Forget everything but the calibration's prior; the pose is (pose, pose_cov)."""
        p = self.params
        self.state = np.zeros(self.size)
        self.state[:3] = pose
        self.cov = np.diag(
            [1.0, 1.0, 1.0, math.radians(p.mount_yaw_std_deg) ** 2]
            + [p.mount_offset_std**2] * 2
            + [p.range_scale_std**2, p.size_bias_std_px**2]
            + [(p.wheel_ratio_std / (2.0 * p.geometry.half_track)) ** 2, p.lens_k1_std**2]
            + [p.landmark_bias_std_px**2] * (self.size - STATE)
        )
        self.cov[:3, :3] = pose_cov

    @property
    def x(self) -> np.ndarray:
        return self.state[:3]

    @x.setter
    def x(self, pose: np.ndarray) -> None:
        self.state[:3] = pose

    @property
    def p(self) -> np.ndarray:
        return self.cov[:3, :3]

    @p.setter
    def p(self, pose_cov: np.ndarray) -> None:
        self.cov[:3, :3] = pose_cov

    def predict(self, distance: float, turn: float, dt: float | None = None) -> None:
        """Advance by one odometry step: `distance` [m] forward, `turn` [rad] (encoders'), in
        `dt` [s] (None: at the noise's reference speed)."""
        p = self.params
        self.state, self.cov = predict(
            self.state,
            self.cov,
            distance,
            turn,
            self.noise,
            self.drift,
            (p.landmark_bias_std_px, p.landmark_bias_length),
            dt,
        )

    def true_turn(self, distance: float, turn: float) -> float:
        """The encoders' `turn` corrected by the turn per metre the filter has learned."""
        return turn + float(self.state[TURN_BIAS]) * distance

    def correct_landmark(
        self,
        z: np.ndarray,
        r: np.ndarray,
        landmark: np.ndarray,
        camera_xy: np.ndarray,
        size_px: float = 0.0,
        bias_index: int | None = None,
        lens: tuple[float, float] = (0.0, 0.0),
    ) -> bool:
        """Fuse one landmark (map (2,)) seen at rover-frame z (2,), covariance r (2, 2).

        `size_px`: the sighting's apparent radius [px]; `bias_index`: where the state holds
        this landmark's own size bias; `lens`: its sensitivity to the lens's error (see
        `landmark_model`).
        """
        h, jac = landmark_model(self.state, landmark, camera_xy, size_px, bias_index, lens)
        y = np.asarray(z, dtype=float) - h
        nis = self.landmark_nis(z, r, landmark, camera_xy, size_px, bias_index, lens)
        if nis > self.params.landmark_gate_chi2:
            return False
        self.state, self.cov, _ = update(self.state, self.cov, y, jac, r)
        return True

    def landmark_nis(
        self,
        z: np.ndarray,
        r: np.ndarray,
        landmark: np.ndarray,
        camera_xy: np.ndarray,
        size_px: float = 0.0,
        bias_index: int | None = None,
        lens: tuple[float, float] = (0.0, 0.0),
    ) -> float:
        """Squared Mahalanobis distance of a landmark sighting in its innovation covariance."""
        h, jac = landmark_model(self.state, landmark, camera_xy, size_px, bias_index, lens)
        y = np.asarray(z, dtype=float) - h
        return float(y @ np.linalg.solve(jac @ self.cov @ jac.T + r, y))

    def pose_nis(
        self,
        z: np.ndarray,
        r: np.ndarray,
        range_jac: np.ndarray | None = None,
        own: dict[int, np.ndarray] | None = None,
    ) -> float:
        """Squared Mahalanobis distance of a pose fit in H P H^T + R (see `correct`)."""
        y = innovation(self.x, z)
        h = _pose_jacobian(range_jac, self.size, own)
        return float(y @ np.linalg.solve(h @ self.cov @ h.T + r, y))

    def correct(
        self,
        z: np.ndarray,
        r: np.ndarray,
        may_reset: bool = True,
        range_jac: np.ndarray | None = None,
        own: dict[int, np.ndarray] | None = None,
    ) -> bool:
        """Fuse a pose measurement; False if the gate rejected it.

        `range_jac` (3, 2) is how the fitted pose moves with the range scale and the size bias
        (a fit of ranges 1 % long puts the rover 1 % of their length off), or (3, 5) with the
        mount's yaw and offset before them (a camera turned by a degree turns the fitted
        heading by a degree): with it, the fit is a measurement of the pose and those errors
        together, and a fit seen through a biased camera neither claims more than it knows nor
        pulls the pose where the bias puts it.
        `own`: the columns of the fitted landmarks' own size biases (see `_pose_jacobian`).
        Only measurements with `may_reset` (strong ones) count towards a kidnap reset.
        """
        y = innovation(self.x, z)
        if self.pose_nis(z, r, range_jac, own) <= self.params.gate_chi2:
            h = _pose_jacobian(range_jac, self.size, own)
            self.state, self.cov, _ = update(self.state, self.cov, y, h, r)
            self.rejected = []
            return True
        # the innovation, not z: the filter keeps predicting by odometry, so after a kidnapping
        # the gap between where it thinks it is and where the map says stays about the same
        if not may_reset:
            return False
        self.rejected.append([float(v) for v in y] + [float(v) for v in np.diag(r)])
        if len(self.rejected) >= self.params.reset_after and self._rejections_agree():
            # from nothing known, then the fit as a measurement: the pose where it says, with
            # its covariance and its correlation with the range errors
            self.restart(np.asarray(z, dtype=float), np.diag(np.square(self.params.initial_std)))
            self.state, self.cov, _ = update(
                self.state, self.cov, np.zeros(3), _pose_jacobian(range_jac, self.size, own), r
            )
            self.rejected = []
            return True
        return False

    def _rejections_agree(self) -> bool:
        """Do the recent rejected innovations agree with the latest one (a consistent offset)?"""
        latest = np.array(self.rejected[-1])
        for item in self.rejected[-self.params.reset_after :]:
            past = np.array(item)
            gap = innovation(past[:3], latest[:3])
            scale = np.sqrt(past[3:] + latest[3:]) * 3.0 + np.array([0.3, 0.3, 0.2])
            if np.any(np.abs(gap) > scale):
                self.rejected = self.rejected[-1:]
                return False
        return True

    def position_std(self) -> float:
        """Largest standard deviation of the position [m]."""
        return math.sqrt(max(float(np.linalg.eigvalsh(self.p[:2, :2])[-1]), 0.0))

    def heading_std(self) -> float:
        return math.sqrt(max(float(self.p[2, 2]), 0.0))

    def validation(self) -> str:
        """ "localized" when the covariance is small enough to move, else "scan"."""
        p = self.params
        good = (
            self.position_std() <= p.localized_position_std
            and self.heading_std() <= p.localized_heading_std
        )
        return "localized" if good else "scan"

    def to_dict(self) -> dict[str, Any]:
        return {
            "params": dataclass_to_dict(self.params),
            "noise": dataclass_to_dict(self.noise),
            "state": [float(v) for v in self.state],
            "cov": [[float(v) for v in row] for row in self.cov],
            "rejected": self.rejected,
        }

    @classmethod
    def from_dict(
        cls, data: dict[str, Any], source: str = "<filter>", landmarks: int | None = None
    ) -> PoseFilter:
        """The filter `to_dict` saved; with `landmarks`, a state saved without the landmarks'
        own size biases (an older file) gets them at their prior."""
        state, cov = np.array(data["state"], dtype=float), np.array(data["cov"], dtype=float)
        n = len(state) if state.ndim == 1 else -1
        expected = n if landmarks is None else STATE + landmarks
        if n not in (STATE, expected) or cov.shape != (n, n):
            raise ValueError(
                f"{source}: filter state must be {expected} long (or {STATE}), cov square"
            )
        pose_filter = cls(
            dataclass_from_dict(FilterParams, data["params"], source, "params"),
            dataclass_from_dict(OdometryNoise, data["noise"], source, "noise"),
            expected - STATE,
        )
        pose_filter.state[:n] = state
        pose_filter.cov[:n, :n] = cov
        pose_filter.rejected = [list(map(float, item)) for item in data["rejected"]]
        return pose_filter
