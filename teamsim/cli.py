"""``teamsim``: run a mission, print the paper's table beside ours, run the ablations.

teamsim run --case 3 --seed 1 --out runs/c3   # metrics.json, PNG plots, replay.jsonl.gz
teamsim table --runs 5 [--json] [--jobs 2]    # our table 2.6 beside the paper's
teamsim ablations --runs 2 [--case 3]         # without HF / UHF / optical, jamming, smoke
"""

from __future__ import annotations

import argparse
import gzip
import json
import sys
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

from teamsim.config import ConfigError, default_dict, load_config
from teamsim.configload import deep_merge
from teamsim.metrics import COLUMNS, PAPER, column_means
from teamsim.simulation import Simulation

HEADERS = ("occupancy grid", "imaging complete", "first images", "all images", "3D map")


def _jammer(data: dict[str, Any]) -> dict[str, Any]:
    jam = {"x": 9.0, "y": 6.0, "channels": ["hf", "uhf"], "power_w": 1e-2}
    return deep_merge(data, {"noise_sources": [*data["noise_sources"], jam]})


def _smoke(data: dict[str, Any]) -> dict[str, Any]:
    return deep_merge(
        data, {"building": {"smoke_rooms": 5}, "transmissivity": {"optical": {"smoke": 0.7}}}
    )


ABLATIONS: dict[str, Callable[[dict[str, Any]], dict[str, Any]]] = {
    "baseline": lambda d: d,
    "no HF": lambda d: deep_merge(d, {"disabled_channels": ["hf"]}),
    "no UHF": lambda d: deep_merge(d, {"disabled_channels": ["uhf"]}),
    "no optical": lambda d: deep_merge(d, {"disabled_channels": ["optical"]}),
    "jamming": _jammer,
    "smoke": _smoke,
    "no skip rule": lambda d: deep_merge(d, {"exploration": {"skip_others": False}}),
}


def _config_dict(path: str | None) -> dict[str, Any]:
    data = default_dict()
    if path:
        data = deep_merge(data, json.loads(Path(path).read_text()))
    return data


def run_mission(job: tuple[dict[str, Any], str, int]) -> dict[str, Any]:
    """Run one mission to its end; returns its result without the bulky series."""
    from teamsim.config import config_from_dict

    data, case, seed = job
    result = Simulation(config_from_dict(data, case), seed).run()
    return {k: v for k, v in result.items() if k not in ("series", "links", "events")}


def _run_all(jobs: list[tuple[dict[str, Any], str, int]], workers: int) -> list[dict[str, Any]]:
    if workers <= 1:
        return [run_mission(j) for j in jobs]
    with ProcessPoolExecutor(max_workers=workers) as pool:
        return list(pool.map(run_mission, jobs))


def _fmt(v: float | None) -> str:
    return "   -  " if v is None else f"{v:6.0f}"


def table(runs: int, workers: int, config: str | None) -> dict[str, Any]:
    """Means over seeds 1..runs of each case, beside the paper's table 2.6."""
    data = _config_dict(config)
    jobs = [(data, case, seed) for case in ("1", "2", "3") for seed in range(1, runs + 1)]
    results = _run_all(jobs, workers)
    cases = {}
    for case in ("1", "2", "3"):
        mine = [r for r in results if r["case"] == case]
        cases[case] = {**column_means(mine), "runs": len(mine)}
    return {"cases": cases, "paper": PAPER}


def print_table(obj: dict[str, Any]) -> None:
    print("case  " + "  ".join(f"{h:>22}" for h in HEADERS))
    print("      " + "  ".join(f"{'ours':>10} {'paper':>11}" for _ in HEADERS))
    for case, row in obj["cases"].items():
        cells = [f"{_fmt(row[c]):>10} {PAPER[case][c]:>11}" for c in COLUMNS]
        print(f"{case:<6}" + "  ".join(cells))


def ablations(runs: int, case: str, workers: int, config: str | None) -> dict[str, Any]:
    base = _config_dict(config)
    jobs = [(fn(base), case, seed) for fn in ABLATIONS.values() for seed in range(1, runs + 1)]
    results = _run_all(jobs, workers)
    out = {}
    for k, name in enumerate(ABLATIONS):
        mine = results[k * runs : (k + 1) * runs]
        out[name] = {**column_means(mine), "ended": sorted({str(r["end_reason"]) for r in mine})}
    return {"case": case, "runs": runs, "variants": out}


def print_ablations(obj: dict[str, Any]) -> None:
    print(f"ablations, case {obj['case']}, mean of {obj['runs']} runs (s; - = never reached)")
    print(f"{'variant':<12}" + "".join(f"{h:>18}" for h in HEADERS) + "  ended")
    for name, row in obj["variants"].items():
        print(
            f"{name:<12}"
            + "".join(f"{_fmt(row[c]):>18}" for c in COLUMNS)
            + "  "
            + "; ".join(row["ended"])
        )


def run_one(
    case: str, seed: int, out: Path | None, config: str | None, replay_every_s: float
) -> dict[str, Any]:
    """One mission; with ``out``, writes metrics.json, replay.jsonl.gz and the plots."""
    cfg = load_config(case, path=config)
    sim = Simulation(cfg, seed)
    if out is None:
        return sim.run()
    out.mkdir(parents=True, exist_ok=True)
    with gzip.open(out / "replay.jsonl.gz", "wt") as replay:
        next_frame = 0.0
        while not sim.done:
            if sim.time_s >= next_frame:
                replay.write(json.dumps(sim.snapshot()) + "\n")
                next_frame += replay_every_s
            sim.step()
        replay.write(json.dumps(sim.snapshot()) + "\n")
    result = sim.result()
    (out / "metrics.json").write_text(json.dumps(result, indent=1))
    from teamsim import plots
    from teamsim.radio import noise_map

    b = sim.world.building
    trans = {c: b.crop(f.transmissivity) for c, f in sim.world.channels.items()}
    noise = {c: noise_map(b, trans[c], cfg.noise_sources, c, cropped=True) for c in trans}
    plots.progress(result, out)
    plots.links(result, out)
    plots.maps(b.crop(b.code), trans, noise, out)
    return result


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="teamsim", description="Heterogeneous team exploration over intermittent links."
    )
    sub = parser.add_subparsers(dest="cmd", required=True)
    p_run = sub.add_parser("run", help="run one mission")
    p_run.add_argument("--case", default="3", choices=("1", "2", "3"))
    p_run.add_argument("--seed", type=int, default=1)
    p_run.add_argument("--out", type=Path)
    p_run.add_argument("--replay-every", type=float, default=20.0, help="simulated s per frame")
    p_tab = sub.add_parser("table", help="our table 2.6 beside the paper's")
    p_tab.add_argument("--runs", type=int, default=5)
    p_tab.add_argument("--json", action="store_true")
    p_tab.add_argument("--ablations", action="store_true", help="the ablation table instead")
    p_abl = sub.add_parser("ablations", help="the effect of losing a channel, jamming, smoke")
    p_abl.add_argument("--runs", type=int, default=2)
    p_abl.add_argument("--case", default="3", choices=("1", "2", "3"))
    p_abl.add_argument("--json", action="store_true")
    for p in (p_run, p_tab, p_abl):
        p.add_argument("--config", help="JSON file merged over the defaults")
    for p in (p_tab, p_abl):
        p.add_argument("--jobs", type=int, default=1, help="worker processes")
    args = parser.parse_args(argv)
    try:
        if args.cmd == "run":
            result = run_one(args.case, args.seed, args.out, args.config, args.replay_every)
            print(json.dumps({"metrics": result["metrics"], "end_reason": result["end_reason"],
                              "unreachable": result["unreachable"]}, indent=1))  # fmt: skip
        elif args.cmd == "ablations" or args.ablations:
            obj = ablations(args.runs, getattr(args, "case", "3"), args.jobs, args.config)
            print(json.dumps(obj)) if args.json else print_ablations(obj)
        else:
            obj = table(args.runs, args.jobs, args.config)
            print(json.dumps(obj)) if args.json else print_table(obj)
    except (ConfigError, OSError, json.JSONDecodeError) as exc:
        print(f"teamsim: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
