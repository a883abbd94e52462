"""Our table 2.6 and the ablations over seeds: means, 95 % intervals, orderings, verdicts.

Missions run in worker processes; each (config, case, seed) is simulated once per process
(runs are deterministic for a seed, so the ablations' baseline is the table's case).
"""

from __future__ import annotations

import json
import math
from concurrent.futures import ProcessPoolExecutor
from typing import Any

from teamsim.claims import VARIANTS
from teamsim.config import config_from_dict
from teamsim.metrics import BLOCKS, COLUMNS, PAPER
from teamsim.simulation import Simulation
from teamsim.stats import mean_ci, seeds_holding

CASES = ("1", "2", "3")
HEADERS = ("occupancy grid", "imaging complete", "first images", "all images", "3D map")
Job = tuple[dict[str, Any], str, int]
_DONE: dict[str, dict[str, Any]] = {}


def run_mission(job: Job) -> dict[str, Any]:
    """Run one mission to its end; returns its result without the bulky series."""
    data, case, seed = job
    result = Simulation(config_from_dict(data, case), seed).run()
    return {k: v for k, v in result.items() if k not in ("series", "links", "events")}


def _expected_cost(job: Job) -> float:
    """Rough simulated length of a mission, relative to case 3's: pictures over WiFi take
    about five times as long, one rover alone about twice."""
    data, case, _ = job
    cost = {"1": 2.0, "2": 1.2}.get(case, 1.0)
    return cost * (5.0 if "optical" in data.get("disabled_channels", []) else 1.0)


def run_all(jobs: list[Job], workers: int) -> list[dict[str, Any]]:
    """Each job's result, in order; a job run before in this process is not run again.
    The longest missions start first, so that no worker is left alone with one at the end."""
    keys = [json.dumps(j, sort_keys=True) for j in jobs]
    todo = {k: j for k, j in zip(keys, jobs, strict=True) if k not in _DONE}
    order = sorted(todo, key=lambda k: -_expected_cost(todo[k]))
    if workers <= 1 or len(todo) <= 1:
        done = [run_mission(todo[k]) for k in order]
    else:
        with ProcessPoolExecutor(max_workers=min(workers, len(todo))) as pool:
            done = list(pool.map(run_mission, [todo[k] for k in order]))
    _DONE.update(zip(order, done, strict=True))
    return [_DONE[k] for k in keys]


def table_jobs(runs: int, data: dict[str, Any]) -> list[Job]:
    return [(data, c, s) for c in CASES for s in range(1, runs + 1)]


def ablation_jobs(runs: int, case: str, data: dict[str, Any]) -> list[Job]:
    seeds = range(1, runs + 1)
    return [(v.transform(data), case, s) for v in VARIANTS.values() for s in seeds]


def cell(values: list[float | None]) -> dict[str, Any]:
    """Mean and 95 % interval of one column over seeds (None if a seed never reached it)."""
    missed = sum(v is None for v in values)
    if missed:
        return {"mean": None, "ci95": None, "missed": missed}
    mean, lo, hi = mean_ci([float(v) for v in values if v is not None])
    return {"mean": mean, "ci95": None if lo is None else [lo, hi], "missed": 0}


def table(runs: int, workers: int, data: dict[str, Any]) -> dict[str, Any]:
    """Each case over seeds 1..runs beside the paper's table 2.6.

    ``cases[c][col]`` is the mean (today's key), ``cases[c][col + "_ci95"]`` its interval;
    ``orders[col]`` says on how many seeds case 3 < case 2 < case 1 holds."""
    seeds = range(1, runs + 1)
    results = run_all(table_jobs(runs, data), workers)
    by = {(r["case"], r["seed"]): r["metrics"] for r in results}
    cases: dict[str, Any] = {}
    for c in CASES:
        row: dict[str, Any] = {"runs": runs}
        for col in (*COLUMNS, BLOCKS):
            got = cell([by[c, s][col] for s in seeds])
            row[col], row[col + "_ci95"] = got["mean"], got["ci95"]
            if got["missed"]:
                row[col + "_missed"] = got["missed"]
        row["per_seed"] = {col: [by[c, s][col] for s in seeds] for col in COLUMNS}
        cases[c] = row
    orders = {
        col: {"held": seeds_holding([[by[c, s][col] for c in CASES] for s in seeds]), "of": runs}
        for col in COLUMNS
    }
    return {"cases": cases, "paper": PAPER, "orders": orders, "runs": runs}


def _num(v: float | None) -> str:
    return "-" if v is None else f"{v:.0f}"


def _interval(ci: list[float] | None) -> str:
    return "" if ci is None else f" [{ci[0]:.0f}, {ci[1]:.0f}]"


# issue 14's targets: each cell's mean within 25 % of the paper's (goal 15 %); each
# column's order case 3 < 2 < 1 on at least 8 of 10 seeds (goal: all)
CELL_TARGET, CELL_GOAL, ORDER_SHARE = 0.25, 0.15, 0.8


def _cell_mark(ours: float | None, paper: float) -> str:
    if ours is None:
        return "MISSES (never reached)"
    off = ours / paper - 1
    if abs(off) > CELL_TARGET:
        return f"{100 * off:+.0f}%  MISSES target 25%"
    return f"{100 * off:+.0f}%  ok" + (", goal 15% met" if abs(off) <= CELL_GOAL else "")


def print_table(obj: dict[str, Any]) -> None:
    n = obj["runs"]
    print(f"table 2.6: mean of {n} seeds [95% interval] beside the paper's (s; - = never)")
    print(f"  {'':<18}{'ours':>24}   {'paper':>11}   off, target 25% (goal 15%)")
    for c, row in obj["cases"].items():
        print(f"case {c}")
        for col, head in zip(COLUMNS, HEADERS, strict=True):
            ours = _num(row[col]) + _interval(row[col + "_ci95"])
            mark = _cell_mark(row[col], PAPER[c][col])
            print(f"  {head:<18}{ours:>24}   paper {PAPER[c][col]:>5}   {mark}")
        blocks = _num(row[BLOCKS]) + _interval(row[BLOCKS + "_ci95"])
        print(f"  {'3D map, blocks*':<18}{blocks:>24}   (our cloud model, not the paper's)")
    offs = [
        abs(row[col] / PAPER[c][col] - 1) if row[col] is not None else math.inf
        for c, row in obj["cases"].items()
        for col in COLUMNS
    ]
    within = sum(o <= CELL_TARGET for o in offs)
    print(f"cells within 25% of the paper's: {within} of {len(offs)} (target {len(offs)}); "
          f"within 15%: {sum(o <= CELL_GOAL for o in offs)} (goal {len(offs)})")  # fmt: skip
    need = -(-int(ORDER_SHARE * 10) * n // 10)
    print(f"order case 3 < 2 < 1, seeds holding it (target {need} of {n}, goal {n}):")
    for col, head in zip(COLUMNS, HEADERS, strict=True):
        o = obj["orders"][col]
        mark = "MISSES" if o["held"] < need else "ok" + (", goal met" if o["held"] == n else "")
        print(f"  {head:<18}{o['held']:>3} of {o['of']}   {mark}")
    print("* 50 MB blocks, 300 s each, 50 instances (section 2.5); the table's column uses")
    print("  the paper's rule instead: first pictures at the cloud + 1000 s.")


def verdict(expect: str, diffs: list[float], completed: int, runs: int) -> str:
    if expect == "completes":
        return "holds" if completed == runs else "does not hold"
    if len(diffs) < 2:
        return "not resolved at this N"
    _, lo, hi = mean_ci(diffs)
    assert lo is not None and hi is not None
    if lo > 0:
        return "holds"
    if hi < 0:
        return "does not hold"
    return "not resolved at this N"


def seeds_needed(diffs: list[float]) -> int | None:
    """About how many paired seeds would make the interval of the mean difference exclude
    zero, if the mean and spread stay as measured: (1.96 sd / |mean|)^2. None without a
    spread or with a mean of zero."""
    if len(diffs) < 2:
        return None
    mean = math.fsum(diffs) / len(diffs)
    sd = math.sqrt(math.fsum((d - mean) ** 2 for d in diffs) / (len(diffs) - 1))
    if mean == 0 or sd == 0:
        return None
    return math.ceil((1.96 * sd / abs(mean)) ** 2)


def ablations(runs: int, case: str, workers: int, data: dict[str, Any]) -> dict[str, Any]:
    """Each variant over seeds 1..runs: its columns, and the difference from the baseline
    (paired by seed) in the column its claim speaks of, with the verdict."""
    results = run_all(ablation_jobs(runs, case, data), workers)
    per = {name: results[k * runs : (k + 1) * runs] for k, name in enumerate(VARIANTS)}
    base = per["baseline"]
    out: dict[str, Any] = {}
    for name, v in VARIANTS.items():
        mine = per[name]
        row: dict[str, Any] = {col: cell([r["metrics"][col] for r in mine])["mean"]
                               for col in COLUMNS}  # fmt: skip
        row["ended"] = sorted({str(r["end_reason"]) for r in mine})
        row["usage"] = {k: math.fsum(r["usage"][k] for r in mine) / len(mine)
                        for k in mine[0]["usage"]}  # fmt: skip
        if v.exercise:
            row["exercise"] = list(v.exercise)
        if v.expect:
            pairs = [(r["metrics"][v.metric], b["metrics"][v.metric])
                     for r, b in zip(mine, base, strict=True)]  # fmt: skip
            diffs = [a - b for a, b in pairs if a is not None and b is not None]
            completed = sum(r["metrics"]["map_3d_complete_s"] is not None for r in mine)
            mean, lo, hi = mean_ci(diffs) if diffs else (None, None, None)
            row["seeds_needed"] = seeds_needed(diffs)
            row.update(
                claim=v.claim, section=v.section, metric=v.metric, expect=v.expect,
                diff_s=mean, diff_ci95=None if lo is None else [lo, hi],
                paired_runs=len(diffs), completed=completed,
                verdict=verdict(v.expect, diffs, completed, runs),
            )  # fmt: skip
        out[name] = row
    return {"case": case, "runs": runs, "variants": out}


def print_ablations(obj: dict[str, Any]) -> None:
    n = obj["runs"]
    print(f"ablations, case {obj['case']}, {n} seeds (s; - = never reached)")
    print(f"{'variant':<14}" + "".join(f"{h:>18}" for h in HEADERS))
    for name, row in obj["variants"].items():
        print(f"{name:<14}" + "".join(f"{_num(row[c]):>18}" for c in COLUMNS))
    print("\nclaims, difference from the baseline (paired by seed, mean [95% interval]):")
    for name, row in obj["variants"].items():
        if "claim" not in row:
            continue
        diff = "-" if row["diff_s"] is None else f"{row['diff_s']:+.0f} s"
        print(f"{name}: section {row['section']}: {row['claim']}.")
        print(
            f"    {row['metric']}: {diff}{_interval(row['diff_ci95'])} over "
            f"{row['paired_runs']} paired runs; completed {row['completed']} of {n}; "
            f"expect {row['expect']} -> {row['verdict'].upper()}"
        )
        base_use = obj["variants"]["baseline"]["usage"]
        for key in row.get("exercise", []):
            print(
                f"    exercised, per mission: {key} {base_use[key]:.0f} in the baseline, "
                f"{row['usage'][key]:.0f} here"
            )
        need = row.get("seeds_needed")
        if row["verdict"] == "not resolved at this N" and need is not None:
            print(f"    at this mean and spread, about {need} paired seeds would resolve it")
