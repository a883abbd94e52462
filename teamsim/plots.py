"""PNG plots of a mission: progress per agent (figures 2.8-2.10), link graphs over time,
and the building's maps (figures 2.3-2.4). matplotlib is imported lazily (Agg backend)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def progress(result: dict[str, Any], out: Path) -> list[Path]:
    """occupancy.png, imaging.png (fraction known per agent) and transfer.png (MB)."""
    plt = _pyplot()
    series = result["series"]
    t = [s["t"] for s in series]
    names = list(series[0]["agents"]) if series else []
    paths = []
    for key, title in (
        ("occupancy", "Occupancy grid known"),
        ("imaging", "Imaging progress known"),
    ):
        fig, ax = plt.subplots(figsize=(7, 4))
        for name in names:
            ax.plot(t, [100 * s["agents"][name][key] for s in series], label=name)
        if key == "imaging":
            ax.plot(t, [100 * s["imaged_truth"] for s in series], "k--", label="imaged (truth)")
        ax.set(
            xlabel="time [s]",
            ylabel="% of reachable floor",
            title=f"{title}, case {result['case']}",
        )
        ax.legend()
        path = out / f"{key}.png"
        fig.savefig(path, dpi=100)
        plt.close(fig)
        paths.append(path)
    fig, ax = plt.subplots(figsize=(7, 4))
    for key, label in (
        ("base_received_mb", "at the base"),
        ("cloud_uploaded_mb", "in the cloud"),
        ("cloud_processed_mb", "processed into the 3D map"),
    ):
        ax.plot(t, [s[key] / 1000 for s in series], label=label)
    ax.set(
        xlabel="time [s]", ylabel="pictures [GB]", title=f"Picture transfer, case {result['case']}"
    )
    ax.legend()
    path = out / "transfer.png"
    fig.savefig(path, dpi=100)
    plt.close(fig)
    paths.append(path)
    return paths


def links(result: dict[str, Any], out: Path) -> Path:
    """links.png: number of directed edges per channel over time."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 4))
    samples = result["links"]
    t = [s["t"] for s in samples]
    for ch in ("hf", "uhf", "optical"):
        ax.step(t, [len(s["graphs"].get(ch, [])) for s in samples], where="post", label=ch)
    ax.set(xlabel="time [s]", ylabel="directed edges", title="Link graphs over time")
    ax.legend()
    path = out / "links.png"
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def maps(
    truth: np.ndarray,
    transmissivity: dict[str, np.ndarray],
    noise: dict[str, np.ndarray],
    out: Path,
) -> Path:
    """maps.png: the floor, each channel's transmissivity and noise (log scale)."""
    plt = _pyplot()
    fig, axes = plt.subplots(2, 4, figsize=(14, 6))
    axes[0, 0].imshow(truth, origin="lower", cmap="gray_r")
    axes[0, 0].set_title("floor (free, low, wall)")
    axes[1, 0].axis("off")
    for k, ch in enumerate(("hf", "uhf", "optical"), start=1):
        axes[0, k].imshow(transmissivity[ch], origin="lower", cmap="gray", vmin=0, vmax=1)
        axes[0, k].set_title(f"{ch} transmissivity")
        axes[1, k].imshow(np.log10(noise[ch] + 1e-12), origin="lower", cmap="magma")
        axes[1, k].set_title(f"{ch} noise [log10 W]")
    for ax in axes.ravel():
        ax.set_xticks([])
        ax.set_yticks([])
    path = out / "maps.png"
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path
