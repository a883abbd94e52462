"""A calibration drive of the odometry's noise against the true pose, in the simulator.

    python -m localization.odometry_calibration [--yards mini main] [--speeds 0.4 0.6]
        [--seeds 1 2 3] [--json]

Each path of each yard is driven at each speed (no camera, no localizer); the encoders'
odometry is integrated over one-second windows from the true pose at each window's start and
compared with the true pose at its end. Per (yard, speed) it reports the random walks the
filter's `OdometryNoise` stands for: along the track [m / sqrt(m)] and in heading
[rad / sqrt(m)], after the steady parts (the wheels' mean radius error, a scale per metre,
and their unequal radii, a turn per metre) are taken out by fits through zero, and that
steady turn per metre. This is how `OdometryNoise`'s figures and their speed were measured
(docs/localization.md, round 7); nothing here reaches the localizer.
"""

from __future__ import annotations

import argparse
import json
import math
from typing import Any

import numpy as np

from .evaluate import FRAME_DT
from .odometry import WheelGeometry, body_motion, integrate_pose
from .sim.body import BodyParams, DiffDriveBody
from .sim.drive import FollowerParams, PathFollower, path_start_pose
from .yard import Yard, load_yard


def windows(yard: Yard, path: str, seed: int, speed: float, window_s: float = 1.0) -> np.ndarray:
    """(N, 3) per window: distance driven [m], along-track error [m], heading error [rad]."""
    geometry = WheelGeometry()
    points = yard.paths[path]
    body = DiffDriveBody(yard, BodyParams(geometry=geometry), path_start_pose(points), seed)
    follower = PathFollower(points, 1, geometry, FollowerParams(speed=speed))
    per_window = max(1, round(window_s / FRAME_DT))
    rows = []
    start, odometry, driven, steps = body.pose.copy(), body.pose.copy(), 0.0, 0
    while (command := follower.command(body.pose)) is not None:
        reading = body.step(command[0], command[1], FRAME_DT).odometry
        distance, turn = body_motion(reading.left, reading.right, geometry)
        odometry = integrate_pose(odometry, distance, turn)
        driven, steps = driven + abs(distance), steps + 1
        if steps == per_window:
            truth = body.pose
            travel = truth[:2] - start[:2]
            along = float((odometry[:2] - truth[:2]) @ travel / max(np.linalg.norm(travel), 1e-9))
            heading = (odometry[2] - truth[2] + math.pi) % (2 * math.pi) - math.pi
            rows.append((driven, along, heading))
            start, odometry, driven, steps = body.pose.copy(), body.pose.copy(), 0.0, 0
    return np.array(rows).reshape(-1, 3)


def noise_figures(
    rows: np.ndarray, window_s: float = 1.0, min_distance: float = 0.05
) -> dict[str, float]:
    """The random walks per sqrt(metre) and the steady turn per metre of `windows` rows.

    Windows that barely moved (turns on the spot) are left out: their error is per angle.
    """
    rows = rows[rows[:, 0] > min_distance]
    if len(rows) < 2:
        raise ValueError("too few windows that drove to measure the odometry's noise")
    driven, along, heading = rows.T
    mean_driven = float(np.mean(driven))

    def walk(error: np.ndarray) -> tuple[float, float]:
        steady = float(np.sum(error * driven) / np.sum(driven * driven))
        rest = error - steady * driven
        return steady, math.sqrt(float(np.mean(rest * rest)) / mean_driven)

    _, along_walk = walk(along)
    steady_turn, heading_walk = walk(heading)
    return {
        "windows": len(rows),
        "mean_speed_m_s": mean_driven / window_s,
        "along_m_per_sqrt_m": along_walk,
        "heading_rad_per_sqrt_m": heading_walk,
        "steady_turn_rad_per_m": steady_turn,
    }


def calibrate(yard: Yard, speed: float, seeds: tuple[int, ...]) -> dict[str, float]:
    rows = [windows(yard, path, seed, speed) for path in yard.paths for seed in seeds]
    return noise_figures(np.vstack(rows))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--yards", nargs="+", default=["mini", "main"])
    parser.add_argument("--speeds", type=float, nargs="+", default=[0.4, 0.6], help="[m/s]")
    parser.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args(argv)
    results: list[dict[str, Any]] = []
    for name in args.yards:
        yard = load_yard(name)
        for speed in args.speeds:
            results.append({"yard": name, "speed_m_s": speed, **calibrate(yard, speed, args.seeds)})
    if args.json:
        print(json.dumps({"odometry_noise": results}))
        return 0
    for r in results:
        print(
            f"{r['yard']:<5} at {r['speed_m_s']:.2f} m/s (mean {r['mean_speed_m_s']:.2f}): along "
            f"{r['along_m_per_sqrt_m']:.4f} m/sqrt(m), heading {r['heading_rad_per_sqrt_m']:.3f} "
            f"rad/sqrt(m), steady turn {r['steady_turn_rad_per_m']:.3f} rad/m "
            f"({r['windows']} windows)"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
