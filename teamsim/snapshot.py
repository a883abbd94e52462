"""JSON snapshots of a running mission, small enough to stream (under ~64 KB).

Grids are cropped to the floor and run-length encoded in row-major order:
``{"shape": [h, w], "scale": s, "runs": [value, count, value, count, ...]}``. If a grid's
runs would be too many, it is downsampled by ``scale`` first (each block keeps its maximum
code, so walls and imaged cells stay visible).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from teamsim.metrics import link_graphs

if TYPE_CHECKING:
    from teamsim.simulation import Simulation

MAX_RUNS = 1500


def rle(grid: np.ndarray) -> list[int]:
    """Runs ``[v0, n0, v1, n1, ...]`` of a 2-D grid in row-major order."""
    flat = np.asarray(grid).ravel().astype(np.int64)
    if flat.size == 0:
        return []
    edges = np.flatnonzero(np.diff(flat)) + 1
    starts = np.concatenate(([0], edges))
    counts = np.diff(np.concatenate((starts, [flat.size])))
    out = np.empty(2 * starts.size, dtype=np.int64)
    out[0::2] = flat[starts]
    out[1::2] = counts
    return [int(v) for v in out]


def unrle(runs: list[int], shape: tuple[int, int]) -> np.ndarray:
    values = np.asarray(runs[0::2], dtype=np.int64)
    counts = np.asarray(runs[1::2], dtype=np.int64)
    return np.repeat(values, counts).reshape(shape)


def downsample(grid: np.ndarray, scale: int) -> np.ndarray:
    h, w = grid.shape
    hh, ww = -(-h // scale), -(-w // scale)
    padded = np.zeros((hh * scale, ww * scale), dtype=grid.dtype)
    padded[:h, :w] = grid
    return padded.reshape(hh, scale, ww, scale).max(axis=(1, 3))


def encode_grid(grid: np.ndarray, max_runs: int = MAX_RUNS) -> dict[str, Any]:
    scale = 1
    while True:
        g = downsample(grid, scale) if scale > 1 else grid
        runs = rle(g)
        if len(runs) // 2 <= max_runs or min(g.shape) <= 4:
            return {"shape": list(g.shape), "scale": scale, "runs": runs}
        scale *= 2


def build_snapshot(sim: Simulation) -> dict[str, Any]:
    w = sim.world
    b = w.building
    n = max(1, int(w.target.sum()))
    agents = []
    for a in w.agents:
        active = a.active
        agents.append(
            {
                "name": a.name,
                "kind": a.kind,
                "pose": {"x": round(a.x, 3), "y": round(a.y, 3), "heading": round(a.heading, 4)},
                "battery": round(a.energy_fraction(), 4),
                "storage_mb": round(a.storage_mb, 2),
                "storage_capacity_mb": a.spec.storage_mb,
                "active": None if active is None else {"id": active.id, "kind": active.kind},
                "occupancy": encode_grid(b.crop(a.occ.data)),
                "imaging": encode_grid(b.crop(a.img.data).astype(np.int8)),
                "occupancy_known": float(np.count_nonzero((a.occ.data != 0) & w.target) / n),
                "imaged": float(np.count_nonzero(a.img.data & w.target) / n),
                "revisions": {"occ": a.occ.id, "img": a.img.id, "pool": a.pool.id},
            }
        )
    pool = [c.to_json() for c in w.base.pool.data.values()][-40:]
    return {
        "time_s": w.time_s,
        "case": sim.config.case,
        "seed": sim.seed,
        "done": sim.done,
        "end_reason": sim.end_reason,
        "resolution_m": b.resolution_m,
        "floor_shape": list(b.floor_shape),
        "codes": {"unknown": 0, "free": 1, "low": 2, "wall": 3},
        "agents": agents,
        "links": link_graphs(w),
        "base_pool": pool,
        "progress": {
            "metrics": dict(sim.recorder.milestones),
            "imaged_truth": float(np.count_nonzero(w.imaged_truth & w.target) / n),
            "base_received_mb": round(w.base_received_mb, 2),
            "cloud_uploaded_mb": round(w.cloud.uploaded_mb, 2),
            "cloud_processed_mb": round(w.cloud.processed_mb, 2),
        },
    }
