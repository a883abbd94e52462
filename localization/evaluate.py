"""Evaluation in the simulator: drive a set path, localize from the rendered frames, score it.

    python -m localization.evaluate --yard mini --path lap --seed 1 [--detector spheres|apriltag]
        [--render ideal|realistic] [--odom-hz 10|50] [--laps K] [--out DIR] [--json]
        [--config tuning.json]

`--yard` is a shipped yard's name or a yard file. The rover starts at the path's first point
with an unknown pose (the localizer's covariance is huge) and follows the path by its true pose
at `--speed`; the encoders report at `--odom-hz` and the camera runs at 10 frames per second.
`--render realistic` (the default) renders through a camera whose lens, mount, lighting and
motion differ from what the localizer is told (see `sim.realism`); `ideal` renders exactly the
localizer's camera model. Errors are counted from the first frame
at which the localizer says "localized" (`first_fix_frame`); dead reckoning from the true start
(odometry alone) is scored over the same frames. Consistency: the normalized estimation error
squared e^T P^-1 e of the pose (3 dof; about 3 on average for an honest filter) per frame,
its mean (`nees_mean`) and the share of frames inside the 99 % bound (`inside_99_share`).
Identification compares the identities of the
winning matches with the landmarks truly nearest each sighting. `--out` writes PNG plots.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from .camera import CameraModel
from .geometry import world_to_rover
from .jsonconf import ConfigError
from .localizer import Localizer, LocalizerConfig, load_config
from .odometry import WheelOdometry, body_motion, integrate_pose
from .sim.body import BodyParams, DiffDriveBody
from .sim.drive import FollowerParams, PathFollower, path_start_pose
from .sim.render import CameraRenderer, RenderParams
from .yard import SphereLandmark, Yard, YardError, load_yard

FRAME_DT = 0.1  # [s] between camera frames
CHI2_3DOF_99 = 11.345
RENDER_MODES = ("ideal", "realistic")


@dataclass
class Trace:
    """Per-frame records of a run, for scores and plots."""

    time: list[float] = field(default_factory=list)
    truth: list[np.ndarray] = field(default_factory=list)
    estimate: list[np.ndarray] = field(default_factory=list)
    cov: list[np.ndarray] = field(default_factory=list)
    odometry: list[np.ndarray] = field(default_factory=list)
    status: list[str] = field(default_factory=list)
    frame_seconds: list[float] = field(default_factory=list)


@dataclass
class Frame:
    """One camera frame of a drive: the encoder readings since the last, the truth, the image."""

    time: float  # [s] since the start
    readings: list[WheelOdometry]
    truth: np.ndarray  # (3,) the true pose when the frame was taken
    image: np.ndarray


# Each random process of a drive has its own generator, seeded from the run's seed, so that
# one consuming more numbers cannot shift another: the ground's slip (drawn per slip interval
# of the body's clock, whatever the encoder rate, see sim.body) and the camera (its true lens
# and mount, its light, its per-frame gain and pixel noise: drawn per frame). The encoders draw
# nothing: their only error is the tick, whose remainder they carry, so their count at any rate
# is the wheels' turning to within half a tick. The path follower steers by the true pose and
# the detectors are deterministic, so the same seed is the same drive, the same frames and the
# same detections at 10 Hz and at 50 Hz.
GROUND_SEED_OFFSET = 0
CAMERA_SEED_OFFSET = 1000


class Drive:
    """A set path driven in the simulator, frame by frame, without any localizer.

    `frames()` yields a Frame per camera frame (every FRAME_DT of the body's clock) with the
    `odom_hz` encoder readings of the interval before it.
    """

    def __init__(
        self,
        yard: Yard,
        path: str,
        seed: int,
        config: LocalizerConfig,
        laps: int = 1,
        speed: float | None = None,
        render: str = "realistic",
        odom_hz: int = 10,
    ) -> None:
        if path not in yard.paths:
            raise ValueError(
                f"yard {yard.name} has no path {path!r}; it has {', '.join(yard.paths)}"
            )
        if render not in RENDER_MODES:
            raise ValueError(f"render must be one of {', '.join(RENDER_MODES)}, not {render!r}")
        if odom_hz < 10 or odom_hz % 10:
            raise ValueError(f"--odom-hz must be a multiple of the camera's 10 Hz, not {odom_hz}")
        self.per_frame = odom_hz // 10
        points = yard.paths[path]
        self.body = DiffDriveBody(
            yard,
            BodyParams(geometry=config.filter.geometry),
            path_start_pose(points),
            seed + GROUND_SEED_OFFSET,
        )
        self.renderer = CameraRenderer(
            yard,
            config.camera,
            RenderParams(realistic=render == "realistic"),
            seed + CAMERA_SEED_OFFSET,
        )
        follower_params = FollowerParams(speed=speed or (0.4 if max(yard.size) < 10 else 0.6))
        self.follower = PathFollower(points, laps, config.filter.geometry, follower_params)
        self.max_frames = int(4000 * laps * max(yard.size) / 8.0)
        self.collisions = 0

    def frames(self) -> Iterator[Frame]:
        dt = FRAME_DT / self.per_frame
        for index in range(self.max_frames):
            command = self.follower.command(self.body.pose)
            if command is None:
                return
            readings = []
            for _ in range(self.per_frame):
                step = self.body.step(command[0], command[1], dt)
                self.collisions += step.collided
                readings.append(step.odometry)
            image = self.renderer.render(self.body.pose)
            yield Frame((index + 1) * FRAME_DT, readings, self.body.pose.copy(), image)


def _rmse(errors: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(errors)))) if len(errors) else float("nan")


def run(
    yard: Yard,
    path: str,
    seed: int,
    detector: str = "spheres",
    laps: int = 1,
    config: LocalizerConfig | None = None,
    speed: float | None = None,
    render: str = "realistic",
    odom_hz: int = 10,
) -> tuple[dict[str, Any], Trace]:
    """Drive `path` of `yard` `laps` times; the scores (JSON-ready) and the trace."""
    base = config or LocalizerConfig()
    config = LocalizerConfig(
        camera=base.camera,
        detector=detector,
        spheres=base.spheres,
        apriltags=base.apriltags,
        odometry=base.odometry,
        memory=base.memory,
        matcher=base.matcher,
        filter=base.filter,
    )
    drive = Drive(yard, path, seed, config, laps, speed, render, odom_hz)
    localizer = Localizer.for_yard(yard, config)
    mapped = {
        lm.id: (lm.x, lm.y)
        for lm in yard.landmarks
        if isinstance(lm, SphereLandmark) == (detector == "spheres")
    }
    names = sorted(mapped)
    mapped_xy = np.array([mapped[n] for n in names])
    dead_reckoning = drive.body.pose.copy()
    trace = Trace()
    confusion: dict[str, dict[str, int]] = {}
    accepted = rejected = 0
    for frame in drive.frames():
        for reading in frame.readings:
            distance, turn = body_motion(reading.left, reading.right, drive.body.params.geometry)
            dead_reckoning = integrate_pose(dead_reckoning, distance, turn)
            localizer.on_odometry(reading)
        estimate = localizer.on_image(frame.image)
        trace.frame_seconds.append(sum(v for k, v in estimate.timings.items() if "." not in k))
        if estimate.match is not None:
            accepted += estimate.accepted
            rejected += not estimate.accepted
            if estimate.accepted:
                true_rover = world_to_rover(frame.truth, mapped_xy)
                for obs, name in zip(
                    estimate.match.observations, estimate.match.identities, strict=True
                ):
                    truth = names[int(np.argmin(np.linalg.norm(true_rover - obs.position, axis=1)))]
                    row = confusion.setdefault(truth, {})
                    row[name] = row.get(name, 0) + 1
        trace.time.append(frame.time)
        trace.truth.append(frame.truth)
        trace.estimate.append(estimate.pose)
        trace.cov.append(estimate.cov)
        trace.odometry.append(dead_reckoning.copy())
        trace.status.append(estimate.status)
    collisions = drive.collisions
    scores = _scores(
        yard, path, seed, detector, laps, trace, confusion, accepted, rejected, collisions
    )
    scores.update(render=render, odom_hz=odom_hz)
    return scores, trace


def nees(truth: np.ndarray, estimate: np.ndarray, cov: np.ndarray) -> np.ndarray:
    """(N,) e^T P^-1 e of pose errors e = estimate - truth (heading wrapped), covs (N, 3, 3)."""
    error = np.asarray(estimate, dtype=float) - truth
    error[:, 2] = (error[:, 2] + math.pi) % (2 * math.pi) - math.pi
    return np.einsum("ni,ni->n", error, np.linalg.solve(cov, error[..., None])[..., 0])


def _scores(
    yard: Yard,
    path: str,
    seed: int,
    detector: str,
    laps: int,
    trace: Trace,
    confusion: dict[str, dict[str, int]],
    accepted: int,
    rejected: int,
    collisions: int,
) -> dict[str, Any]:
    first = next((i for i, s in enumerate(trace.status) if s == "localized"), len(trace.status))
    truth = np.array(trace.truth).reshape(-1, 3)[first:]
    est = np.array(trace.estimate).reshape(-1, 3)[first:]
    odo = np.array(trace.odometry).reshape(-1, 3)[first:]

    def errors(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        position = np.linalg.norm(a[:, :2] - truth[:, :2], axis=1)
        heading = np.degrees((a[:, 2] - truth[:, 2] + math.pi) % (2 * math.pi) - math.pi)
        return position, heading

    pos, head = errors(est)
    covs = np.array(trace.cov).reshape(-1, 3, 3)[first:]
    consistency = nees(truth, est, covs) if len(truth) else np.zeros(0)
    odo_pos, odo_head = errors(odo)
    total = sum(sum(row.values()) for row in confusion.values())
    correct = sum(row.get(name, 0) for name, row in confusion.items())
    position_rmse = _rmse(pos)
    return {
        "yard": yard.name,
        "path": path,
        "detector": detector,
        "seed": seed,
        "laps": laps,
        "frames": len(trace.status),
        "first_fix_frame": first,
        "position_rmse_m": position_rmse,
        "heading_rmse_deg": _rmse(head),
        "nees_mean": float(consistency.mean()) if len(consistency) else float("nan"),
        "inside_99_share": float(np.mean(consistency <= CHI2_3DOF_99)) if len(consistency) else 0.0,
        "max_position_error_m": float(pos.max()) if len(pos) else float("nan"),
        "odometry_position_rmse_m": _rmse(odo_pos),
        "odometry_heading_rmse_deg": _rmse(odo_head),
        "improvement_over_odometry": _rmse(odo_pos) / position_rmse if position_rmse > 0 else 0.0,
        "identification_accuracy": correct / total if total else float("nan"),
        "identifications": total,
        "confusion": {k: dict(sorted(v.items())) for k, v in sorted(confusion.items())},
        "matches_accepted": accepted,
        "matches_rejected": rejected,
        "localized_fraction": float(np.mean([s == "localized" for s in trace.status[first:]]))
        if first < len(trace.status)
        else 0.0,
        "collisions": collisions,
        "median_frame_ms": float(np.median(trace.frame_seconds) * 1e3)
        if trace.frame_seconds
        else 0.0,
    }


def format_report(scores: dict[str, Any]) -> str:
    """Human-readable figures and the confusion matrix."""
    lines = [
        f"yard {scores['yard']}  path {scores['path']}  detector {scores['detector']}  "
        f"seed {scores['seed']}  laps {scores['laps']}  render {scores['render']}  "
        f"odometry {scores['odom_hz']} Hz  frames {scores['frames']}  "
        f"first fix at frame {scores['first_fix_frame']}",
        f"{'':24}{'localizer':>12}{'odometry':>12}{'target':>12}",
        f"{'position RMSE [m]':24}{scores['position_rmse_m']:12.3f}"
        f"{scores['odometry_position_rmse_m']:12.3f}{'<= 0.05':>12}",
        f"{'heading RMSE [deg]':24}{scores['heading_rmse_deg']:12.2f}"
        f"{scores['odometry_heading_rmse_deg']:12.2f}{'<= 2':>12}",
        f"improvement over odometry: {scores['improvement_over_odometry']:.1f}x   "
        f"max position error {scores['max_position_error_m']:.3f} m   "
        f"matches accepted/rejected {scores['matches_accepted']}/{scores['matches_rejected']}",
        f"mean NEES {scores['nees_mean']:.2f} (1.5 to 4.5)   inside the 99 % bound "
        f"{100 * scores['inside_99_share']:.1f} % (>= 90 %)",
        f"identification accuracy {scores['identification_accuracy']:.3f} "
        f"({scores['identifications']} identifications)   "
        f"median pipeline {scores['median_frame_ms']:.2f} ms/frame",
        "confusion (rows: true landmark, columns: identified as):",
    ]
    confusion = scores["confusion"]
    columns = sorted({c for row in confusion.values() for c in row} | set(confusion))
    width = max([len(c) for c in columns] + [6]) + 1
    lines.append(" " * width + "".join(f"{c:>{width}}" for c in columns))
    for name in columns:
        row = confusion.get(name, {})
        lines.append(f"{name:<{width}}" + "".join(f"{row.get(c, 0):>{width}}" for c in columns))
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m localization.evaluate",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--yard", required=True, help="shipped yard name or yard file")
    parser.add_argument("--path", required=True, help="a named path of the yard")
    parser.add_argument("--seed", type=int, required=True)
    parser.add_argument("--detector", choices=("spheres", "apriltag"), default="spheres")
    parser.add_argument("--render", choices=RENDER_MODES, default="realistic")
    parser.add_argument("--odom-hz", type=int, choices=(10, 50), default=10)
    parser.add_argument("--laps", type=int, default=1)
    parser.add_argument("--speed", type=float, default=None, help="[m/s]")
    parser.add_argument("--config", help="localizer tuning JSON")
    parser.add_argument("--out", help="directory for PNG plots")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args(argv)
    cv2.setNumThreads(1)
    try:
        yard = load_yard(args.yard)
        config = load_config(args.config) if args.config else LocalizerConfig()
        if args.laps < 1:
            raise ValueError("--laps must be at least 1")
        scores, trace = run(
            yard,
            args.path,
            args.seed,
            args.detector,
            args.laps,
            config,
            args.speed,
            args.render,
            args.odom_hz,
        )
    except (YardError, ConfigError, ValueError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    if args.out:
        from .plots import write_plots  # matplotlib only when plotting

        scores["plots"] = write_plots(yard, trace, scores, Path(args.out))
    print(json.dumps(scores) if args.json else format_report(scores))
    return 0


__all__ = ["CameraModel", "Drive", "Frame", "Trace", "format_report", "main", "run"]

if __name__ == "__main__":
    raise SystemExit(main())
