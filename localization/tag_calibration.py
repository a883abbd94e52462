"""A calibration drive of the AprilTags' ranges against the truth, in the simulator.

    python -m localization.tag_calibration [--yards mini main] [--seeds 1 2 3] [--every N]
        [--json]

Each path of each yard is driven on the realistic render (the evaluation's drive, `Drive`) and
every tag the detector reports is compared with the truth: its range from the camera as the
detector gives it (through the nominal camera) against the true distance from the true camera
to the tag's centre. A range from an apparent size goes as the focal length, so the true
camera's focal error (known here, not to the localizer) is taken out first; what is left,
times the sighting's apparent half side r [px], is the size error in pixels that would give
it, the quantity the filter's size biases hold (a range seen at r px is (1 + k + b / r) times
the true one). Per drive it reports the shared part (the median over all its sightings) and
per tag the mean about it and its spread, and over the drives of one yard whether a tag's own
error repeats from drive to drive and seed to seed (the same printed tag, another camera and
light) or not. This is how the tags' own size bias was measured (docs/localization.md,
round 8); nothing here reaches the localizer.
"""

from __future__ import annotations

import argparse
import json
import math
from typing import Any

import cv2
import numpy as np

from .apriltags import AprilTagDetector
from .evaluate import Drive
from .geometry import world_to_rover
from .localizer import LocalizerConfig
from .yard import TagLandmark, Yard, load_yard


def sightings(
    yard: Yard,
    path: str,
    seed: int,
    every: int = 1,
    render: str = "realistic",
    frames: int | None = None,
) -> np.ndarray:
    """(N, 5) per tag sighting: tag index, frame, true range [m] (on the floor plane, from the
    true camera), relative range error with the true focal error taken out, apparent half
    side [px]. `frames`: stop after that many frames (None: the whole drive)."""
    config = LocalizerConfig(detector="apriltag")
    drive = Drive(yard, path, seed, config, render=render)
    tags = yard.tags()
    index = {tag.id: i for i, tag in enumerate(tags)}
    detector = AprilTagDetector(config.camera, tags, config.apriltags)
    true_camera = drive.renderer.true_camera
    eye = np.array([true_camera.x, true_camera.y])
    nominal = np.array([config.camera.x, config.camera.y])
    # a range from a size is f_nominal / f_true times the true one
    focal = config.camera.focal_px / true_camera.focal_px
    rows = []
    for number, frame in enumerate(drive.frames()):
        if frames is not None and number >= frames:
            break
        if number % every:
            continue
        for obs in detector.detect(frame.image, None):
            tag: TagLandmark = tags[index[obs.candidates[0][0]]]
            centre = world_to_rover(frame.truth, np.array([[tag.x, tag.y]]))[0]
            # on the floor plane, as the filter takes it: the detector's point is where the
            # true camera saw the tag, placed about the nominal camera
            true_range = float(np.linalg.norm(centre - eye))
            seen = float(np.linalg.norm(obs.position - nominal))
            error = seen / (focal * true_range) - 1.0
            rows.append((index[tag.id], number, true_range, error, obs.radius_px))
    return np.array(rows, dtype=float).reshape(-1, 5)


def per_tag(rows: np.ndarray, names: list[str]) -> dict[str, Any]:
    """The drive's shared size error [px] (median) and each tag's mean about it [px]."""
    size_error = rows[:, 3] * rows[:, 4]
    shared = float(np.median(size_error)) if len(rows) else float("nan")
    tags = {}
    for i, name in enumerate(names):
        mine = rows[:, 0] == i
        if mine.sum() < 10:
            continue
        own = size_error[mine] - shared
        tags[name] = {
            "sightings": int(mine.sum()),
            "range_m": [float(rows[mine, 2].min()), float(rows[mine, 2].max())],
            "mean_px": float(own.mean()),
            "scatter_px": float(own.std()),
            "mean_range_error_percent": float(100 * rows[mine, 3].mean()),
        }
    return {"shared_px": shared, "tags": tags}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--yards", nargs="+", default=["mini", "main"])
    parser.add_argument("--paths", nargs="+", default=None, help="all of each yard's if unset")
    parser.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    parser.add_argument("--every", type=int, default=1, help="use every N-th frame")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args(argv)
    cv2.setNumThreads(1)
    results: list[dict[str, Any]] = []
    for name in args.yards:
        yard = load_yard(name)
        names = [tag.id for tag in yard.tags()]
        for path in args.paths or list(yard.paths):
            if path not in yard.paths:
                continue
            for seed in args.seeds:
                rows = sightings(yard, path, seed, args.every)
                results.append({"yard": name, "path": path, "seed": seed, **per_tag(rows, names)})
    summary = spread(results)
    if args.json:
        print(json.dumps({"drives": results, "tags": summary}))
        return 0
    for r in results:
        print(f"{r['yard']} {r['path']} seed {r['seed']}: shared {r['shared_px']:+.3f} px")
        for tag, t in r["tags"].items():
            print(
                f"  {tag:8} {t['sightings']:4} sightings at {t['range_m'][0]:4.1f} to "
                f"{t['range_m'][1]:4.1f} m: own {t['mean_px']:+.3f} px (scatter "
                f"{t['scatter_px']:.3f}), range {t['mean_range_error_percent']:+.2f} %"
            )
    for key, s in summary.items():
        print(
            f"{key:14} own bias over {s['drives']} drives: mean {s['mean_px']:+.3f} px, "
            f"drive to drive {s['between_drives_px']:.3f} px"
        )
    return 0


def spread(results: list[dict[str, Any]]) -> dict[str, Any]:
    """Per yard and tag: its own bias's mean over the drives and its spread between them."""
    seen: dict[str, list[float]] = {}
    for r in results:
        for tag, t in r["tags"].items():
            seen.setdefault(f"{r['yard']} {tag}", []).append(t["mean_px"])
    return {
        key: {
            "drives": len(v),
            "mean_px": float(np.mean(v)),
            "between_drives_px": float(np.std(v)) if len(v) > 1 else math.nan,
        }
        for key, v in seen.items()
    }


if __name__ == "__main__":
    raise SystemExit(main())
