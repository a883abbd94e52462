"""Benchmark of the localizer on one core: speed per frame and stage, and accuracy.

    python bench/localization.py [--quick] [--json]

Prints each figure of issue 3 beside its target:
- the whole pipeline per 640x480 frame (detection, memory, matching, filter; not rendering),
  median, with the ball detector (<= 10 ms) and with AprilTags (<= 15 ms), and per stage;
- the two-stage ball search against a single full-resolution search on the same frames: the
  speed-up (>= 3x) and the share of detections both find;
- matching five observations with three candidate identities each (<= 5 ms);
- accuracy and consistency in the simulator (issue 14) on every shipped path of both yards,
  both detectors, seeds 1 to 3, on the realistic render, with the encoders at 10 Hz and at
  50 Hz: position RMSE (<= 0.05 m), heading RMSE (<= 2 deg), mean NEES (1.5 to 4.5), share
  of frames inside the 99 % bound (>= 90 %), and each figure at 50 Hz within 10 % of the same
  run at 10 Hz; the improvement over odometry alone is printed beside. The two rates are one
  drive (the same true path, slip and frames: `evaluate.Drive`), so the rate check is paired:
  each figure's relative difference |f50 - f10| / f10, with no absolute floor (a 3 mm against
  3.5 mm RMSE on the same drive is a 17 % effect of the rate, not noise). Beside it, the
  figure's seed-to-seed spread (the standard deviation over the seeds at 10 Hz), the scale of
  how much the figure moves between drives, is printed for comparison, not used to pass.
  `--quick` runs each yard's `lap` with seed 1 only; `--jobs N` runs N simulations at once (2
  by default), `--seeds`, `--yards` and `--detectors` choose a part of the table,
  `--accuracy-only` skips the timings.

Times are the CPU time of this (single) thread, with OpenCV and BLAS held to one thread: on a
machine shared with others, wall-clock time mostly measures the neighbours. The per-stage
figures come from the localizer's own wall-clock timings and are indicative.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
# run as a script, this file's folder comes first on the path and its name would shadow
# the localization package
_HERE = Path(__file__).resolve().parent
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != _HERE]
if str(_HERE.parent) not in sys.path:
    sys.path.insert(0, str(_HERE.parent))

import argparse  # noqa: E402
import json  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402
from typing import Any  # noqa: E402

import cv2  # noqa: E402
import numpy as np  # noqa: E402

from localization import evaluate  # noqa: E402
from localization.detection import Observation  # noqa: E402
from localization.geometry import world_to_rover  # noqa: E402
from localization.localizer import Localizer, LocalizerConfig  # noqa: E402
from localization.matching import Matcher, MatcherParams  # noqa: E402
from localization.sim import (  # noqa: E402
    BodyParams,
    CameraRenderer,
    DiffDriveBody,
    PathFollower,
    RenderParams,
    path_start_pose,
)
from localization.sim.drive import FollowerParams  # noqa: E402
from localization.spheres import SphereDetector, SphereDetectorParams  # noqa: E402
from localization.yard import load_yard  # noqa: E402


def recorded_drive(yard_name: str, frames: int, seed: int = 5):
    """Odometry readings and rendered frames of a drive along the yard's lap."""
    yard = load_yard(yard_name)
    config = LocalizerConfig()
    points = yard.paths["lap"]
    body = DiffDriveBody(yard, BodyParams(), path_start_pose(points), seed)
    renderer = CameraRenderer(yard, config.camera, RenderParams(), seed)
    follower = PathFollower(points, 3, config.filter.geometry, FollowerParams())
    record = []
    for _ in range(frames):
        command = follower.command(body.pose) or (0.0, 0.0)
        step = body.step(command[0], command[1], 0.1)
        record.append((step.odometry, renderer.render(body.pose)))
    return yard, record


def pipeline_timings(yard, record, detector: str) -> dict[str, float]:
    """Median milliseconds per frame of the whole pipeline and of each stage."""
    localizer = Localizer.for_yard(yard, LocalizerConfig(detector=detector))
    totals: list[float] = []
    stages: dict[str, list[float]] = {}
    for odometry, image in record:
        start = time.thread_time()
        localizer.on_odometry(odometry)
        estimate = localizer.on_image(image)
        totals.append(time.thread_time() - start)
        for name, seconds in estimate.timings.items():
            stages.setdefault(name, []).append(seconds)
    result = {"total": statistics.median(totals) * 1e3}
    result.update({name: statistics.median(v) * 1e3 for name, v in stages.items()})
    return result


def two_stage_against_full(yard, record) -> dict[str, float]:
    """Median detection times of the two searches and the share of common detections."""
    params = SphereDetectorParams(use_projection=False)
    camera = LocalizerConfig().camera
    two = SphereDetector(camera, yard.spheres(), params)
    full = SphereDetector(
        camera, yard.spheres(), SphereDetectorParams(coarse_scale=1, use_projection=False)
    )
    times: dict[str, list[float]] = {"two_stage": [], "full": []}
    both = only_one = 0
    for _, image in record:
        found = {}
        for name, detector in (("two_stage", two), ("full", full)):
            start = time.thread_time()
            found[name] = detector.detect(image, None)
            times[name].append(time.thread_time() - start)
        a = np.array([o.pixel for o in found["two_stage"]]).reshape(-1, 2)
        b = np.array([o.pixel for o in found["full"]]).reshape(-1, 2)
        for points, others in ((a, b), (b, a)):
            for point in points:
                close = len(others) and np.min(np.linalg.norm(others - point, axis=1)) < 2.0
                both += bool(close)
                only_one += not close
    two_ms = statistics.median(times["two_stage"]) * 1e3
    full_ms = statistics.median(times["full"]) * 1e3
    return {
        "two_stage_ms": two_ms,
        "full_resolution_ms": full_ms,
        "speedup": full_ms / two_ms,
        "same_detections": both / max(1, both + only_one),
    }


def matching_time(repeats: int = 200) -> float:
    """Median milliseconds to match five observations with three candidate identities each."""
    rng = np.random.default_rng(0)
    names = [f"lm{i}" for i in range(10)]
    landmarks = {
        n: (float(x), float(y)) for n, (x, y) in zip(names, rng.uniform(0, 8, (10, 2)), strict=True)
    }
    pose = np.array([3.0, 4.0, 0.5])
    observations = []
    for i in range(5):
        rover = world_to_rover(pose, np.array([landmarks[names[i]]]))[0] + rng.normal(0, 0.01, 2)
        candidates = ((names[i], 0.6), (names[(i + 4) % 10], 0.25), (names[(i + 7) % 10], 0.15))
        observations.append(
            Observation(float(rover[0]), float(rover[1]), ((1e-4, 0.0), (0.0, 1e-4)), candidates)
        )
    matcher = Matcher(landmarks, MatcherParams())
    times = []
    for _ in range(repeats):
        start = time.thread_time()
        match = matcher.match(observations)
        times.append(time.thread_time() - start)
    assert match is not None and np.allclose(match.pose[:2], pose[:2], atol=0.05)
    return statistics.median(times) * 1e3


ACCURACY_KEYS = (
    "yard",
    "path",
    "detector",
    "seed",
    "odom_hz",
    "frames",
    "position_rmse_m",
    "heading_rmse_deg",
    "nees_mean",
    "inside_99_share",
    "odometry_position_rmse_m",
    "improvement_over_odometry",
    "identification_accuracy",
)
RATE_KEYS = ("position_rmse_m", "heading_rmse_deg", "nees_mean", "inside_99_share")


def _one_run(job: tuple[str, str, str, int, int]) -> dict[str, Any]:
    yard_name, path, detector, seed, odom_hz = job
    cv2.setNumThreads(1)
    scores, _ = evaluate.run(
        load_yard(yard_name), path, seed, detector, render="realistic", odom_hz=odom_hz
    )
    return {k: scores[k] for k in ACCURACY_KEYS}


def accuracy(
    quick: bool,
    jobs: int,
    seeds: tuple[int, ...],
    yards: tuple[str, ...] = ("mini", "main"),
    detectors: tuple[str, ...] = ("spheres", "apriltag"),
) -> list[dict[str, Any]]:
    """Every (yard, path, detector, seed) at 10 and 50 Hz, with the 50 Hz drift beside.

    Each cell is printed to stderr as it finishes, so a long run shows its progress.
    """
    work, length = [], {}
    for yard_name in yards:
        yard = load_yard(yard_name)
        paths = ["lap"] if quick else list(yard.paths)
        for path in paths:
            points = np.asarray(yard.paths[path], dtype=float)
            length[yard_name, path] = float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum())
        for detector in detectors:
            for path in paths:
                for seed in (1,) if quick else seeds:
                    work += [(yard_name, path, detector, seed, hz) for hz in (10, 50)]
    # the longest drives first, so that the last minutes are not one long run alone (each
    # pair of rates stays together: the rows below pair them up)
    work.sort(key=lambda job: -length[job[0], job[1]])
    start = time.monotonic()
    results: list[dict[str, Any]] = []

    def progress(result: dict[str, Any]) -> None:
        results.append(result)
        print(
            f"[{len(results)}/{len(work)} {time.monotonic() - start:5.0f} s] {_cell_line(result)}",
            file=sys.stderr,
            flush=True,
        )

    if jobs > 1:
        from multiprocessing import Pool

        with Pool(jobs) as pool:
            for result in pool.imap(_one_run, work, chunksize=1):
                progress(result)
    else:
        for job in work:
            progress(_one_run(job))
    return pair_rates(results)


def pair_rates(results: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Rows of (10 Hz, 50 Hz) runs of one drive, with the rate check's figures beside.

    `rate_drift`: each figure's |f50 - f10| / |f10|; `rate_difference`: |f50 - f10|;
    `seed_spread`: the figure's standard deviation over the seeds of the same yard, path and
    detector at 10 Hz (absent with one seed).
    """
    runs = []
    for slow, fast in zip(results[::2], results[1::2], strict=True):
        if (slow["odom_hz"], fast["odom_hz"]) != (10, 50):
            raise ValueError("results must come as (10 Hz, 50 Hz) pairs of one drive")
        row = dict(slow)
        row["at_50_hz"] = {k: fast[k] for k in RATE_KEYS}
        row["rate_difference"] = {k: abs(fast[k] - slow[k]) for k in RATE_KEYS}
        row["rate_drift"] = {k: abs(fast[k] - slow[k]) / max(abs(slow[k]), 1e-9) for k in RATE_KEYS}
        runs.append(row)
    groups: dict[tuple[str, str, str], list[dict[str, Any]]] = {}
    for row in runs:
        groups.setdefault((row["yard"], row["path"], row["detector"]), []).append(row)
    for rows in groups.values():
        if len(rows) > 1:
            spread = {k: statistics.stdev(r[k] for r in rows) for k in RATE_KEYS}
            for row in rows:
                row["seed_spread"] = spread
    return runs


TARGETS = {
    "position_rmse_m": ("<= 0.05 m", lambda v: v <= 0.05),
    "heading_rmse_deg": ("<= 2 deg", lambda v: v <= 2.0),
    "nees_mean": ("1.5 to 4.5", lambda v: 1.5 <= v <= 4.5),
    "inside_99_share": (">= 90 %", lambda v: v >= 0.9),
}


def _figures(figures: dict[str, Any]) -> str:
    """One run's four figures, each marked short of its target with a '!'."""
    marks = {k: " " if ok(figures[k]) else "!" for k, (_, ok) in TARGETS.items()}
    return (
        f"{figures['position_rmse_m']:6.3f}{marks['position_rmse_m']} "
        f"{figures['heading_rmse_deg']:5.2f}{marks['heading_rmse_deg']} "
        f"{figures['nees_mean']:5.2f}{marks['nees_mean']} "
        f"{100 * figures['inside_99_share']:5.1f}{marks['inside_99_share']}"
    )


def _cell_line(result: dict[str, Any]) -> str:
    return (
        f"{result['yard']:5} {result['path']:9} {result['detector']:9} seed {result['seed']} "
        f"{result['odom_hz']:2} Hz: {_figures(result)}"
    )


def _meets(row: dict[str, Any]) -> dict[str, bool]:
    checks = {}
    for label, figures in (("10 Hz", row), ("50 Hz", row["at_50_hz"])):
        for key, (_, ok) in TARGETS.items():
            checks[f"{key} {label}"] = ok(figures[key])
    checks["50 Hz within 10 %"] = max(row["rate_drift"].values()) <= 0.10
    return checks


def _print_timings(figures: dict[str, Any]) -> None:
    sp, tag, cs = (
        figures["pipeline_spheres_ms"],
        figures["pipeline_apriltag_ms"],
        figures["circle_search"],
    )
    print("figure                                         measured      target")
    print(f"pipeline per frame, ball detector (median)   {sp['total']:8.2f} ms   <= 10 ms")
    print(f"pipeline per frame, AprilTags (median)       {tag['total']:8.2f} ms   <= 15 ms")
    for label, stages in (("balls", sp), ("tags", tag)):
        text = ", ".join(f"{k} {v:.2f}" for k, v in stages.items() if k != "total")
        print(f"  stages ({label}) [ms]: {text}")
    print(
        f"two-stage vs full-resolution circle search   {cs['speedup']:8.1f} x    >= 3 x"
        f"  ({cs['two_stage_ms']:.2f} vs {cs['full_resolution_ms']:.2f} ms, "
        f"{100 * cs['same_detections']:.0f} % same detections)"
    )
    print(
        f"matching 5 observations x 3 candidates       {figures['matching_5x3_ms']:8.2f} ms"
        "   <= 5 ms"
    )


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--json", action="store_true")
    parser.add_argument(
        "--jobs", type=int, default=min(2, os.cpu_count() or 1), help="simulations at once"
    )
    parser.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    parser.add_argument("--yards", nargs="+", default=["mini", "main"], help="shipped yards")
    parser.add_argument(
        "--detectors", nargs="+", choices=("spheres", "apriltag"), default=["spheres", "apriltag"]
    )
    parser.add_argument("--accuracy-only", action="store_true", help="skip the timings")
    args = parser.parse_args()
    cv2.setNumThreads(1)
    figures: dict[str, Any] = {}
    if not args.accuracy_only:
        yard, record = recorded_drive("mini", 60 if args.quick else 300)
        figures.update(
            pipeline_spheres_ms=pipeline_timings(yard, record, "spheres"),
            pipeline_apriltag_ms=pipeline_timings(yard, record, "apriltag"),
            circle_search=two_stage_against_full(yard, record),
            matching_5x3_ms=matching_time(),
        )
    figures["accuracy"] = accuracy(
        args.quick, args.jobs, tuple(args.seeds), tuple(args.yards), tuple(args.detectors)
    )
    rows = figures["accuracy"]
    both = rows + [r["at_50_hz"] for r in rows]
    worst = {
        "position_rmse_m": max(r["position_rmse_m"] for r in both),
        "heading_rmse_deg": max(r["heading_rmse_deg"] for r in both),
        "nees_mean_low": min(r["nees_mean"] for r in both),
        "nees_mean_high": max(r["nees_mean"] for r in both),
        "inside_99_share": min(r["inside_99_share"] for r in both),
        "rate_drift": max(max(r["rate_drift"].values()) for r in rows),
        "rate_pairs_within_10_percent": sum(max(r["rate_drift"].values()) <= 0.10 for r in rows),
        "rate_pairs": len(rows),
        "improvement_over_odometry": min(r["improvement_over_odometry"] for r in rows),
    }
    failing = {
        f"{r['yard']} {r['path']} {r['detector']} seed {r['seed']}": [
            name for name, ok in _meets(r).items() if not ok
        ]
        for r in rows
    }
    figures["accuracy_worst"] = worst
    figures["accuracy_failing"] = {k: v for k, v in failing.items() if v}
    figures["accuracy_targets_met"] = not figures["accuracy_failing"]
    if args.json:
        print(json.dumps(figures))
        return 0
    if not args.accuracy_only:
        _print_timings(figures)
    print(
        "accuracy, realistic render: position RMSE [m], heading RMSE [deg], mean NEES, "
        "inside the 99 % bound [%] ('!' marks a figure short of its target)"
    )
    print(
        f"{'yard':5} {'path':9} {'detector':9} {'seed':4} | {'10 Hz':28} | {'50 Hz':28} | "
        "drift (position, heading, NEES, inside 99 %)  odometry"
    )
    targets = "  ".join(label for label, _ in TARGETS.values())
    print(f"{'targets':31} | {targets} (each rate) | each <= 10 %")
    for r in rows:
        drift = max(r["rate_drift"].values())
        each = " ".join(f"{100 * r['rate_drift'][k]:5.1f}" for k in RATE_KEYS)
        print(
            f"{r['yard']:5} {r['path']:9} {r['detector']:9} {r['seed']:4} | "
            f"{_figures(r)} | {_figures(r['at_50_hz'])} | "
            f"{each} %{' ' if drift <= 0.1 else '!'} "
            f"{r['improvement_over_odometry']:5.1f} x"
        )
    spreads = [r for r in rows if "seed_spread" in r]
    if spreads:
        print(
            "10 -> 50 Hz difference against the seed-to-seed spread (std over seeds at 10 Hz), "
            "largest per figure:"
        )
        for key in RATE_KEYS:
            worst_row = max(spreads, key=lambda r: r["rate_difference"][key])
            print(
                f"  {key:18} difference {worst_row['rate_difference'][key]:.4g} "
                f"({worst_row['yard']} {worst_row['path']} {worst_row['detector']} seed "
                f"{worst_row['seed']}), seed spread there {worst_row['seed_spread'][key]:.4g}"
            )
    print(
        f"worst: position {worst['position_rmse_m']:.3f} m (<= 0.05), heading "
        f"{worst['heading_rmse_deg']:.2f} deg (<= 2), mean NEES {worst['nees_mean_low']:.2f} to "
        f"{worst['nees_mean_high']:.2f} (1.5 to 4.5), inside 99 % "
        f"{100 * worst['inside_99_share']:.1f} % (>= 90 %), 10 -> 50 Hz drift "
        f"{100 * worst['rate_drift']:.0f} % (<= 10 %; {worst['rate_pairs_within_10_percent']} of "
        f"{worst['rate_pairs']} pairs within)"
    )
    for run, missed in figures["accuracy_failing"].items():
        print(f"  short of target: {run}: {', '.join(missed)}")
    print("all accuracy targets met" if figures["accuracy_targets_met"] else "targets not all met")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
