"""Benchmark of the team simulation against the dissertation's table 2.6.

    python bench/teamsim.py [--runs 5] [--jobs 2] [--json]

Figures, each printed beside its target:
- reproduction: over the seeds, every column orders case 3 < case 2 < case 1 (the paper
  has every pair apart by more than 5 %), and "3D map complete" case 1 / case 3 lies within
  30 % of the paper's 3400 / 1750;
- speed: one case-3 mission at least 100 times faster than simulated time on one core
  (measured on this process's CPU time, and on the wall clock), and the five-run table
  (15 missions) in under five minutes of wall clock.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

# run as a script, this file's folder comes first on the path and its name would shadow
# the teamsim package
_HERE = Path(__file__).resolve().parent
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != _HERE]

from teamsim.cli import table  # noqa: E402
from teamsim.config import load_config  # noqa: E402
from teamsim.metrics import COLUMNS, PAPER  # noqa: E402
from teamsim.simulation import Simulation  # noqa: E402

PAPER_RATIO = PAPER["1"]["map_3d_complete_s"] / PAPER["3"]["map_3d_complete_s"]


def speed(seed: int = 1) -> dict[str, float]:
    sim = Simulation(load_config("3"), seed)
    wall0, cpu0 = time.perf_counter(), time.process_time()
    sim.run()
    wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    return {
        "case3_sim_s": sim.time_s,
        "case3_wall_s": wall,
        "case3_cpu_s": cpu,
        "case3_speedup_cpu": sim.time_s / cpu,
        "case3_speedup_wall": sim.time_s / wall,
    }


def apart(a: float, b: float) -> bool:
    return abs(a - b) > 0.05 * max(a, b)


def reproduction(obj: dict) -> dict[str, object]:
    cases = obj["cases"]
    orders = {}
    for col in COLUMNS:
        ours = [cases[c][col] for c in ("1", "2", "3")]
        paper = [PAPER[c][col] for c in ("1", "2", "3")]
        ok = all(v is not None for v in ours)
        for hi, lo in ((0, 1), (1, 2)):
            if ok and apart(paper[hi], paper[lo]):
                ok = ours[lo] < ours[hi]
        orders[col] = ok
    c1, c3 = cases["1"]["map_3d_complete_s"], cases["3"]["map_3d_complete_s"]
    ratio = None if not c1 or not c3 else c1 / c3
    return {
        "orders": orders,
        "all_columns_order": all(orders.values()),
        "map3d_ratio": ratio,
        "map3d_ratio_paper": PAPER_RATIO,
        "map3d_ratio_within_30pct": ratio is not None and abs(ratio / PAPER_RATIO - 1) <= 0.30,
    }


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    fast = speed()
    t0 = time.perf_counter()
    obj = table(args.runs, args.jobs, None)
    table_s = time.perf_counter() - t0
    rep = reproduction(obj)
    figures = {**fast, "table_wall_s": table_s, "table_runs": args.runs, "table_jobs": args.jobs,
               **rep, "cases": obj["cases"]}  # fmt: skip
    if args.json:
        print(json.dumps(figures))
        return
    print(f"{'figure':<44}{'ours':>12}{'target':>16}")
    for col in COLUMNS:
        row = [obj["cases"][c][col] for c in ("1", "2", "3")]
        shown = "/".join("-" if v is None else f"{v:.0f}" for v in row)
        paper = "/".join(str(PAPER[c][col]) for c in ("1", "2", "3"))
        verdict = "ok" if rep["orders"][col] else "MISSES"  # type: ignore[index]
        print(f"{col + ' case 1/2/3 [s]':<44}{shown:>18}  paper {paper}  order 3<2<1: {verdict}")
    ratio = rep["map3d_ratio"]
    print(f"{'3D map case1/case3':<44}{(ratio or 0):>12.2f}{f'{PAPER_RATIO:.2f} +-30%':>16}")
    for key, label in (("cpu", "CPU time"), ("wall", "wall clock")):
        figure = fast[f"case3_speedup_{key}"]
        print(f"{f'case-3 speed-up, {label} (x real time)':<44}{figure:>12.0f}{'>= 100':>16}")
    print(f"{'five-run table, wall clock [s]':<44}{table_s:>12.0f}{'< 300':>16}")


if __name__ == "__main__":
    main()
