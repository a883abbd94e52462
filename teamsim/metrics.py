"""Mission metrics: the five columns of table 2.6, progress over time (figures 2.8-2.10)
and link graphs over time.

The last column follows the paper's own rule (section 2.5): the cloud is not simulated there,
the 3D map is taken as done ``paper_processing_s`` (1000 s) after the first pictures reach
the cloud, and never before the last pictures have reached the base. Our block-processing
model of the cloud is kept beside it as a second, labelled figure (``map_3d_blocks_s``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from teamsim.building import UNKNOWN
from teamsim.world import World

COLUMNS = (
    "occupancy_grid_s",
    "imaging_complete_s",
    "first_images_to_base_s",
    "all_images_to_base_s",
    "map_3d_complete_s",
)
BLOCKS = "map_3d_blocks_s"  # the 3D map by our block-processing cloud model
PAPER = {
    "1": {"occupancy_grid_s": 2000, "imaging_complete_s": 2400, "first_images_to_base_s": 2400,
          "all_images_to_base_s": 2400, "map_3d_complete_s": 3400},
    "2": {"occupancy_grid_s": 1400, "imaging_complete_s": 1450, "first_images_to_base_s": 1500,
          "all_images_to_base_s": 1500, "map_3d_complete_s": 2500},
    "3": {"occupancy_grid_s": 600, "imaging_complete_s": 1300, "first_images_to_base_s": 750,
          "all_images_to_base_s": 1400, "map_3d_complete_s": 1750},
}  # fmt: skip


@dataclass
class Recorder:
    """Milestones (first time each column's condition holds) and sampled series."""

    milestones: dict[str, float | None] = field(
        default_factory=lambda: dict.fromkeys((*COLUMNS, BLOCKS))
    )
    series: list[dict[str, Any]] = field(default_factory=list)
    links: list[dict[str, Any]] = field(default_factory=list)

    def check(self, w: World) -> None:
        t, cf, ms = w.time_s, w.config.complete_fraction, self.milestones
        target = w.target
        n = max(1, int(target.sum()))
        if ms["occupancy_grid_s"] is None:
            known = np.count_nonzero((w.base.occ.data != UNKNOWN) & target) / n
            if known >= cf:
                ms["occupancy_grid_s"] = t
        if ms["imaging_complete_s"] is None and np.count_nonzero(w.imaged_truth & target) / n >= cf:
            ms["imaging_complete_s"] = t
        if ms["first_images_to_base_s"] is None and w.base_received_mb > 0:
            ms["first_images_to_base_s"] = t
        if ms["all_images_to_base_s"] is None and ms["imaging_complete_s"] is not None:
            held = sum(a.storage_mb for a in w.agents if a is not w.base)
            if held < 1.0 and not any(a.memo.get("camera_on") for a in w.agents):
                ms["all_images_to_base_s"] = t
        last = ms["all_images_to_base_s"]
        delivered = last is not None and w.base_mb < 1e-9
        first = w.cloud.first_upload_s
        if ms["map_3d_complete_s"] is None and delivered and last is not None and first is not None:
            due = max(first + w.config.cloud.paper_processing_s, last)
            if t >= due:
                ms["map_3d_complete_s"] = due
        if ms[BLOCKS] is None and delivered and w.cloud.idle():
            ms[BLOCKS] = t

    def sample(self, w: World) -> None:
        target = w.target
        n = max(1, int(target.sum()))
        agents = {}
        for a in w.agents:
            agents[a.name] = {
                "occupancy": np.count_nonzero((a.occ.data != UNKNOWN) & target) / n,
                "imaging": np.count_nonzero(a.img.data & target) / n,
                "storage_mb": round(a.storage_mb, 3),
                "battery": round(a.energy_fraction(), 4),
            }
        self.series.append(
            {
                "t": w.time_s,
                "agents": agents,
                "imaged_truth": np.count_nonzero(w.imaged_truth & target) / n,
                "base_received_mb": round(w.base_received_mb, 3),
                "cloud_uploaded_mb": round(w.cloud.uploaded_mb, 3),
                "cloud_processed_mb": round(w.cloud.processed_mb, 3),
            }
        )
        self.links.append({"t": w.time_s, "graphs": link_graphs(w)})


def link_graphs(w: World) -> dict[str, list[dict[str, Any]]]:
    """Per channel, the directed edges with their capacity [bit/s]."""
    out: dict[str, list[dict[str, Any]]] = {}
    names = [a.name for a in w.agents]
    for ch, rates in w.rates.items():
        edges = []
        for i, j in zip(*np.nonzero(rates), strict=True):
            edges.append({"from": names[i], "to": names[j], "rate_bps": float(rates[i, j])})
        out[ch] = edges
    return out


def column_means(results: list[dict[str, Any]]) -> dict[str, float | None]:
    """Mean of each column over runs (None if any run missed it)."""
    out: dict[str, float | None] = {}
    for col in COLUMNS:
        values = [r["metrics"][col] for r in results]
        out[col] = None if any(v is None for v in values) else float(np.mean(values))
    return out
