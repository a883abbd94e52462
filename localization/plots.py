"""PNG plots of an evaluation run: paths with covariance ellipses, and errors over time."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from .evaluate import Trace
from .yard import SphereLandmark, Yard


def _ellipse(mean: np.ndarray, cov: np.ndarray, sigmas: float = 3.0) -> np.ndarray:
    """(60, 2) outline of the `sigmas` ellipse of a 2-D Gaussian."""
    values, vectors = np.linalg.eigh(cov)
    angles = np.linspace(0.0, 2.0 * math.pi, 60)
    circle = np.column_stack([np.cos(angles), np.sin(angles)])
    return mean + sigmas * circle * np.sqrt(np.maximum(values, 0.0)) @ vectors.T


def write_plots(yard: Yard, trace: Trace, scores: dict[str, Any], out: Path) -> list[str]:
    """Write path.png and errors.png into `out`; returns their paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    stem = f"{scores['yard']}-{scores['path']}-{scores['detector']}-seed{scores['seed']}"
    truth, est = np.array(trace.truth), np.array(trace.estimate)
    odo, first = np.array(trace.odometry), int(scores["first_fix_frame"])

    fig, ax = plt.subplots(figsize=(7, 7))
    for wall in yard.walls:
        ax.plot(*np.array(wall).T, color="0.3", lw=2)
    for obstacle in yard.obstacles:
        ax.fill(*np.array(obstacle.polygon).T, color="0.7")
    for lm in yard.landmarks:
        ax.plot(
            lm.x,
            lm.y,
            "o" if isinstance(lm, SphereLandmark) else "s",
            ms=6,
            color="tab:red" if isinstance(lm, SphereLandmark) else "k",
        )
    ax.plot(truth[:, 0], truth[:, 1], color="tab:green", lw=1.5, label="true path")
    ax.plot(odo[:, 0], odo[:, 1], color="tab:orange", lw=1, ls="--", label="odometry alone")
    ax.plot(est[first:, 0], est[first:, 1], color="tab:blue", lw=1, label="localizer")
    for i in range(first, len(est), 25):
        outline = _ellipse(est[i, :2], trace.cov[i][:2, :2])
        ax.plot(outline[:, 0], outline[:, 1], color="tab:blue", lw=0.6, alpha=0.7)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(f"{stem}: 3-sigma ellipses every 2.5 s")
    ax.legend(loc="best", fontsize=8)
    path_png = out / f"{stem}-path.png"
    fig.savefig(path_png, dpi=110)
    plt.close(fig)

    t = np.array(trace.time)
    err = np.linalg.norm(est[:, :2] - truth[:, :2], axis=1)
    odo_err = np.linalg.norm(odo[:, :2] - truth[:, :2], axis=1)
    head = np.degrees(np.abs((est[:, 2] - truth[:, 2] + math.pi) % (2 * math.pi) - math.pi))
    odo_head = np.degrees(np.abs((odo[:, 2] - truth[:, 2] + math.pi) % (2 * math.pi) - math.pi))
    sd = np.array([math.sqrt(max(np.linalg.eigvalsh(c[:2, :2])[-1], 0.0)) for c in trace.cov])
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    top.plot(t[first:], err[first:], label="localizer")
    top.plot(t[first:], 3 * sd[first:], color="tab:blue", alpha=0.3, label="3 sigma")
    top.plot(t, odo_err, label="odometry alone", color="tab:orange")
    top.set_ylabel("position error [m]")
    top.set_yscale("log")
    top.legend(fontsize=8)
    bottom.plot(t[first:], head[first:], label="localizer")
    bottom.plot(t, odo_head, label="odometry alone", color="tab:orange")
    bottom.set_ylabel("heading error [deg]")
    bottom.set_xlabel("time [s]")
    bottom.set_yscale("log")
    fig.suptitle(
        f"{stem}: position RMSE {scores['position_rmse_m']:.3f} m, "
        f"heading RMSE {scores['heading_rmse_deg']:.2f} deg"
    )
    errors_png = out / f"{stem}-errors.png"
    fig.savefig(errors_png, dpi=110)
    plt.close(fig)
    return [str(path_png), str(errors_png)]
