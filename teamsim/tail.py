"""Where a mission's time goes before its occupancy grid is complete (``teamsim tail``).

One run, watched tick by tick from outside: it changes nothing in the mission (the same
seed gives the same table). For each rover, over the whole run up to the grid column and
over the last ``window_s`` before it:

- the seconds it drove, turned in place or stood, by its active command;
- the metres it drove, and how many of its ticks added a cell to its own grid or pictures;
- its frontier goals (eq. 2.3): how many, and the metres it drove toward goals farther
  than ``far_m`` chosen while a goal within ``near_m`` was on offer (the turn term of
  table 2.4 outweighing the distance), with the cells those drives added;
- the share of ticks it had a UHF edge to the base (the maps' channel, section 2.4.3).

And for the grid: when the base's copy, the rover's own and the imaging reached the
table's share (``complete_fraction``), and the last cells the base learned (those after its
grid passed ``late_share``): how many patches they form, the largest one's extent, when a
rover first came within ``near_m`` of it, and when it was mapped.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from teamsim.building import UNKNOWN
from teamsim.config import SimConfig
from teamsim.geometry import NEIGHBOURS_8
from teamsim.simulation import Simulation


@dataclass
class _Rover:
    """Tallies for one rover, per period ("all": up to the grid column, "window": its tail)."""

    seconds: dict[str, dict[str, float]] = field(default_factory=dict)
    metres: dict[str, float] = field(default_factory=dict)
    productive: dict[str, int] = field(default_factory=dict)
    ticks: dict[str, int] = field(default_factory=dict)
    uhf: dict[str, int] = field(default_factory=dict)
    picks: list[dict[str, Any]] = field(default_factory=list)


def analyse(
    config: SimConfig,
    seed: int,
    window_s: float = 800.0,
    far_m: float = 5.0,
    near_m: float = 2.0,
    late_share: float = 0.9,
) -> dict[str, Any]:
    """Run ``config`` with ``seed`` to its end and report where the time went (see above)."""
    if window_s <= 0 or far_m <= 0 or near_m <= 0 or not 0 < late_share < 1:
        raise ValueError("window_s, far_m and near_m must be > 0 and late_share in (0, 1)")
    sim = Simulation(config, seed)
    w = sim.world
    target = w.target
    n = max(1, int(target.sum()))
    rovers = [a for a in w.agents if a.kind == "ugv"]
    track: list[tuple[float, dict[str, tuple[float, str, bool, bool]]]] = []
    first_base = np.full(target.shape, np.inf)
    reached: dict[str, float | None] = {"base": None, "rover": None}
    counts = {a.name: _known(a, target) for a in rovers}
    last_pick: dict[str, Any] = {a.name: None for a in rovers}
    picks: dict[str, list[dict[str, Any]]] = {a.name: [] for a in rovers}
    cf = config.complete_fraction
    while not sim.done:
        before = {a.name: (a.x, a.y, a.heading) for a in rovers}
        sim.step()
        t = w.time_s
        new = (w.base.occ.data != UNKNOWN) & target & np.isinf(first_base)
        first_base[new] = t
        if reached["base"] is None and np.isfinite(first_base).sum() >= cf * n:
            reached["base"] = t
        tick: dict[str, tuple[float, str, bool, bool]] = {}
        for a in rovers:
            x0, y0, h0 = before[a.name]
            moved = math.hypot(a.x - x0, a.y - y0)
            turned = abs(math.remainder(a.heading - h0, 2 * math.pi))
            state = "drive" if moved > 1e-9 else "turn" if turned > 1e-9 else "still"
            known, prev = _known(a, target), counts[a.name]
            productive = known != prev
            counts[a.name] = known
            if reached["rover"] is None and known[0] >= cf * n:
                reached["rover"] = t
            uhf = w.rates.get("uhf")
            linked = uhf is not None and bool(uhf[a.index, w.base.index] > 0)
            kind = a.active.kind if a.active is not None else "none"
            pick = a.memo.get("pick")
            if pick is not None and pick is not last_pick[a.name]:
                last_pick[a.name] = pick
                picks[a.name].append({**pick, "driven_m": 0.0, "new_cells": 0})
            grid_s = _grid_s(sim)
            if picks[a.name] and kind in ("image", "explore") and (grid_s is None or t <= grid_s):
                picks[a.name][-1]["driven_m"] += moved
                picks[a.name][-1]["new_cells"] += sum(known) - sum(prev)
            tick[a.name] = (moved, f"{kind}:{state}", productive, linked)
        track.append((t, tick))
    ms = dict(sim.recorder.milestones)
    grid = ms["occupancy_grid_s"] if ms["occupancy_grid_s"] is not None else w.time_s
    start = max(0.0, grid - window_s)
    periods = {"all": (0.0, grid), "window": (start, grid)}
    out_rovers = {}
    for a in rovers:
        out_rovers[a.name] = {
            name: _period(track, picks[a.name], a.name, lo, hi, far_m, near_m)
            for name, (lo, hi) in periods.items()
        }
    return {
        "case": config.case,
        "seed": seed,
        "milestones": ms,
        "window_s": [start, grid],
        "far_m": far_m,
        "near_m": near_m,
        "grid_reached_s": {
            "base": reached["base"],
            "rover_own": reached["rover"],
            "imaging": ms["imaging_complete_s"],
        },
        "rovers": out_rovers,
        "late_cells": _late_cells(sim, first_base, grid, late_share),
    }


def _grid_s(sim: Simulation) -> float | None:
    """The grid column, once reached."""
    return sim.recorder.milestones["occupancy_grid_s"]


def _known(agent: Any, target: np.ndarray) -> tuple[int, int]:
    """Target cells in the agent's own grid and in its own pictures."""
    return (
        int(np.count_nonzero((agent.occ.data != UNKNOWN) & target)),
        int(np.count_nonzero(agent.img.data & target)),
    )


def _period(
    track: list[tuple[float, dict[str, Any]]],
    picks: list[dict[str, Any]],
    name: str,
    lo: float,
    hi: float,
    far_m: float,
    near_m: float,
) -> dict[str, Any]:
    seconds: dict[str, float] = {}
    metres = 0.0
    productive = ticks = linked = 0
    for t, tick in track:
        if not lo < t <= hi:
            continue
        moved, state, new, uhf = tick[name]
        seconds[state] = seconds.get(state, 0.0) + 1.0
        metres += moved
        ticks += 1
        productive += int(new)
        linked += int(uhf)
    mine = [p for p in picks if lo < p["t"] <= hi]
    far = [p for p in mine if p["d_m"] > far_m and p["nearest_m"] <= near_m]
    return {
        "seconds": dict(sorted(seconds.items())),
        "metres": round(metres, 1),
        "productive_share": productive / max(1, ticks),
        "uhf_to_base_share": linked / max(1, ticks),
        "goals": len(mine),
        "far_goals": len(far),
        "far_goal_metres": round(sum(p["driven_m"] for p in far), 1),
        "goal_metres": round(sum(p["driven_m"] for p in mine), 1),
        "far_goal_new_cells": sum(p["new_cells"] for p in far),
        "goal_new_cells": sum(p["new_cells"] for p in mine),
    }


def _late_cells(
    sim: Simulation, first_base: np.ndarray, grid_s: float, late_share: float
) -> dict[str, Any]:
    """The cells the base learned after its grid passed ``late_share`` of the floor and by
    the grid column; the largest patch of them, where it lies and how long it waited."""
    w, b = sim.world, sim.world.building
    known_times = np.sort(first_base[w.target & np.isfinite(first_base)])
    n = int(w.target.sum())
    if known_times.size < math.ceil(late_share * n):
        return {"cells": 0, "patches": 0}
    cut = float(known_times[math.ceil(late_share * n) - 1])
    late = w.target & (first_base > cut) & (first_base <= grid_s)
    unmapped = int(np.count_nonzero(w.target & (first_base > grid_s)))
    patches = _patches(late)
    if not patches:
        return {"after_s": cut, "cells": 0, "patches": 0, "unmapped_at_grid": unmapped}
    big = max(patches, key=len)
    rows = np.array([r for r, _ in big])
    cols = np.array([c for _, c in big])
    xs = [b.centre((int(r), int(c)))[0] for r, c in zip(rows, cols, strict=True)]
    ys = [b.centre((int(r), int(c)))[1] for r, c in zip(rows, cols, strict=True)]
    times = first_base[rows, cols]
    # when the patch first bordered floor the base knew: from then on it was a frontier
    patch = np.zeros(late.shape, bool)
    patch[rows, cols] = True
    rim = _grow(patch) & ~patch & w.target
    rim_times = first_base[rim & np.isfinite(first_base)]
    return {
        "after_s": cut,
        "cells": int(late.sum()),
        "patches": len(patches),
        "unmapped_at_grid": unmapped,
        "largest": {
            "cells": len(big),
            "x_m": [round(min(xs), 2), round(max(xs), 2)],
            "y_m": [round(min(ys), 2), round(max(ys), 2)],
            "frontier_since_s": float(rim_times.min()) if rim_times.size else None,
            "mapped_from_s": float(times.min()),
            "mapped_by_s": float(times.max()),
        },
    }


def _grow(mask: np.ndarray) -> np.ndarray:
    """``mask`` grown by one cell in the 8 directions."""
    out = mask.copy()
    for dr, dc in NEIGHBOURS_8:
        out |= np.roll(np.roll(mask, dr, axis=0), dc, axis=1)
    return out


def _patches(mask: np.ndarray) -> list[list[tuple[int, int]]]:
    """8-connected groups of True cells."""
    left = {(int(r), int(c)) for r, c in np.argwhere(mask)}
    out = []
    while left:
        start = left.pop()
        group, stack = [start], [start]
        while stack:
            r, c = stack.pop()
            for dr, dc in NEIGHBOURS_8:
                nb = (r + dr, c + dc)
                if nb in left:
                    left.remove(nb)
                    group.append(nb)
                    stack.append(nb)
        out.append(group)
    return out


def print_tail(obj: dict[str, Any]) -> None:
    """The report in words, one figure a line."""
    ms, reach = obj["milestones"], obj["grid_reached_s"]
    print(
        f"case {obj['case']}, seed {obj['seed']}: grid column {_s(ms['occupancy_grid_s'])}, "
        f"imaging {_s(ms['imaging_complete_s'])}"
    )
    print(
        f"  complete share reached: base {_s(reach['base'])}, rover's own grid "
        f"{_s(reach['rover_own'])}, imaging {_s(reach['imaging'])}"
    )
    lo, hi = obj["window_s"]
    for name, periods in obj["rovers"].items():
        for label, p in (
            ("whole run", periods["all"]),
            (f"{lo:.0f}-{hi:.0f} s", periods["window"]),
        ):
            secs = ", ".join(f"{k} {v:.0f}" for k, v in p["seconds"].items())
            print(f"  {name}, {label}: {secs} s; {p['metres']:.0f} m driven")
            print(
                f"    ticks adding a cell {p['productive_share']:.0%}; UHF edge to the base "
                f"{p['uhf_to_base_share']:.0%} of ticks"
            )
            print(
                f"    {p['goals']} goals; {p['far_goals']} farther than {obj['far_m']:g} m with "
                f"one within {obj['near_m']:g} m on offer: {p['far_goal_metres']:.0f} of "
                f"{p['goal_metres']:.0f} m driven to goals, {p['far_goal_new_cells']} of "
                f"{p['goal_new_cells']} new cells"
            )
    late = obj["late_cells"]
    print(
        f"  cells the base learned last (after {_s(late.get('after_s'))}): {late['cells']} in "
        f"{late['patches']} patches; {late.get('unmapped_at_grid', 0)} still unknown at the "
        "grid column"
    )
    big = late.get("largest")
    if big:
        print(
            f"    largest: {big['cells']} cells at x {big['x_m'][0]}-{big['x_m'][1]} m, "
            f"y {big['y_m'][0]}-{big['y_m'][1]} m; beside known floor from "
            f"{_s(big['frontier_since_s'])}, mapped {_s(big['mapped_from_s'])} to "
            f"{_s(big['mapped_by_s'])}"
        )


def _s(v: float | None) -> str:
    return "-" if v is None else f"{v:.0f} s"
