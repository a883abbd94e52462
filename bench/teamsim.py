"""Benchmark of the team simulation against the dissertation's table 2.6 and its claims.

    python bench/teamsim.py [--runs 10] [--jobs 2] [--json]

Figures, each printed beside its target (issue 14):
- cells: each of the table's 15 cells (mean over the seeds) within 25 % of the paper's
  (goal 15 %);
- orders: in every column, case 3 < case 2 < case 1 on at least 8 of 10 seeds (goal 10);
- ablations: every claim resolved (its interval excludes zero) or reported as not resolved;
- speed: the 10-seed table and ablations together in under 10 minutes of wall clock, and
  one case-3 mission at least 100 times faster than simulated time.
"""

from __future__ import annotations

import argparse
import json
import resource
import sys
import time
from pathlib import Path

# run as a script, this file's folder comes first on the path and its name would shadow
# the teamsim package
_HERE = Path(__file__).resolve().parent
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != _HERE]

from teamsim import report  # noqa: E402
from teamsim.cli import ablations, table  # noqa: E402
from teamsim.config import load_config  # noqa: E402
from teamsim.metrics import COLUMNS, PAPER  # noqa: E402
from teamsim.simulation import Simulation  # noqa: E402

TOLERANCE, GOAL = 0.25, 0.15


def _cpu() -> float:
    """CPU seconds of this process and its finished workers: on a machine others share,
    the wall clock says as much about them as about us."""
    me, kids = (resource.getrusage(w) for w in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN))
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def speed(seed: int = 1) -> dict[str, float]:
    sim = Simulation(load_config("3"), seed)
    wall0, cpu0 = time.perf_counter(), time.process_time()
    sim.run()
    wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    return {"case3_sim_s": sim.time_s, "case3_speedup_cpu": sim.time_s / cpu,
            "case3_speedup_wall": sim.time_s / wall}  # fmt: skip


def cells(obj: dict) -> list[dict[str, object]]:
    out = []
    for case, row in obj["cases"].items():
        for col in COLUMNS:
            ours, paper = row[col], PAPER[case][col]
            off = None if ours is None else ours / paper - 1
            out.append({"case": case, "column": col, "ours": ours, "paper": paper, "off": off,
                        "ci95": row[col + "_ci95"],
                        "within_25pct": off is not None and abs(off) <= TOLERANCE,
                        "within_15pct": off is not None and abs(off) <= GOAL})  # fmt: skip
    return out


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--runs", type=int, default=10)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--full", action="store_true", help="also print the table and ablations")
    args = parser.parse_args()
    t0, cpu0 = time.perf_counter(), _cpu()
    tab = table(args.runs, args.jobs, None)
    abl = ablations(args.runs, "3", args.jobs, None)
    batch_s, batch_cpu_s = time.perf_counter() - t0, _cpu() - cpu0
    fast = speed()
    rows = cells(tab)
    need = -(-8 * args.runs // 10)  # 8 of 10, scaled to the seeds run
    orders = {c: tab["orders"][c]["held"] for c in COLUMNS}
    claims = {n: v["verdict"] for n, v in abl["variants"].items() if "verdict" in v}
    figures = {
        "runs": args.runs, "jobs": args.jobs, "batch_wall_s": batch_s,
        "batch_cpu_s": batch_cpu_s, **fast,
        "cells": rows, "cells_within_25pct": sum(bool(r["within_25pct"]) for r in rows),
        "cells_within_15pct": sum(bool(r["within_15pct"]) for r in rows),
        "orders_held": orders, "orders_needed": need,
        "orders_ok": sum(v >= need for v in orders.values()),
        "claims": claims,
        "claims_resolved": sum(v != "not resolved at this N" for v in claims.values()),
    }  # fmt: skip
    figures["targets"] = targets(figures, args.runs, args.jobs)
    if args.json:
        print(json.dumps(figures))
        return
    if args.full:
        report.print_table(tab)
        report.print_ablations(abl)
        print()
    print(f"{'cell (mean of ' + str(args.runs) + ' seeds) [s]':<40}{'ours':>8}{'paper':>8}"
          f"{'off':>8}  target +-25% (goal 15%)")  # fmt: skip
    for r in rows:
        ours = "-" if r["ours"] is None else f"{r['ours']:.0f}"
        off = "-" if r["off"] is None else f"{100 * r['off']:+.0f}%"  # type: ignore[operator]
        mark = ("ok, goal met" if r["within_15pct"] else "ok") if r["within_25pct"] else "MISSES"
        print(f"{'case ' + str(r['case']) + ' ' + str(r['column']):<40}{ours:>8}"
              f"{r['paper']:>8}{off:>8}  {mark}")  # fmt: skip
    for col, held in orders.items():
        goal = "goal met" if held == args.runs else f"goal {args.runs}"
        mark = f"ok, {goal}" if held >= need else "MISSES"
        print(f"{'order 3<2<1, ' + col:<40}{held:>5} of {args.runs}"
              f"{'>= ' + str(need):>10}  {mark}")  # fmt: skip
    for name, v in claims.items():
        print(f"{'claim: ' + name:<40}{v:>24}")
    print()
    print(f"{'target':<50}{'measured':>12}{'target':>14}")
    for t in figures["targets"]:
        print(f"{t['name']:<50}{t['measured']:>12}{t['target']:>14}  "
              f"{'ok' if t['met'] else 'MISSES'}")  # fmt: skip
    met = sum(t["met"] for t in figures["targets"])
    print(f"{'targets met':<50}{met:>12}{'of ' + str(len(figures['targets'])):>14}")
    print(
        "(wall clock measured under load: the machine's cores are shared; the CPU time is "
        "the figure that says whether two free cores would meet the wall-clock target)"
    )


def targets(f: dict, runs: int, jobs: int) -> list[dict[str, object]]:
    """Issue 14's targets and goals, each with its measured figure and whether it is met."""
    n_claims = len(f["claims"])
    orders = f["orders_held"]
    return [
        {"name": "cells within 25% of the paper", "measured": f"{f['cells_within_25pct']} of 15",
         "target": "15 of 15", "met": f["cells_within_25pct"] == 15},
        {"name": "cells within 15% (goal)", "measured": f"{f['cells_within_15pct']} of 15",
         "target": "15 of 15", "met": f["cells_within_15pct"] == 15},
        {"name": "columns whose order holds on 8 of 10 seeds",
         "measured": f"{f['orders_ok']} of {len(orders)}", "target": f"{len(orders)} of "
         f"{len(orders)}", "met": f["orders_ok"] == len(orders)},
        {"name": "columns whose order holds on every seed (goal)",
         "measured": f"{sum(v == runs for v in orders.values())} of {len(orders)}",
         "target": f"{len(orders)} of {len(orders)}",
         "met": all(v == runs for v in orders.values())},
        {"name": "claims resolved or reported not resolved",
         "measured": f"{f['claims_resolved']} + {n_claims - f['claims_resolved']}",
         "target": f"{n_claims} of {n_claims}", "met": len(f["claims"]) > 0},
        {"name": "table + ablations, wall clock [s]", "measured": f"{f['batch_wall_s']:.0f}",
         "target": "< 600", "met": f["batch_wall_s"] < 600},
        {"name": f"table + ablations, CPU time [s] ({jobs} workers)",
         "measured": f"{f['batch_cpu_s']:.0f}", "target": f"< {600 * jobs}",
         "met": f["batch_cpu_s"] < 600 * jobs},
        {"name": "case-3 speed-up over simulated time, CPU (x)",
         "measured": f"{f['case3_speedup_cpu']:.0f}", "target": ">= 100",
         "met": f["case3_speedup_cpu"] >= 100},
        {"name": "case-3 speed-up over simulated time, wall (x)",
         "measured": f"{f['case3_speedup_wall']:.0f}", "target": ">= 100",
         "met": f["case3_speedup_wall"] >= 100},
    ]  # fmt: skip


if __name__ == "__main__":
    main()
