"""``teamsim``: run a mission, print the paper's table beside ours, run the ablations.

teamsim run --case 3 --seed 1 --out runs/c3   # metrics.json, PNG plots, replay.jsonl.gz
teamsim table --runs 10 [--json] [--jobs 2]   # our table 2.6 beside the paper's, 95% intervals
teamsim ablations --runs 10 [--case 3]        # each claim tested: difference and verdict
teamsim params [--json]                       # every parameter and where it comes from
teamsim tail --case 1 --seed 7 [--json]       # where a run's time goes before its grid
"""

from __future__ import annotations

import argparse
import gzip
import json
import sys
from pathlib import Path
from typing import Any

from teamsim import report, tail
from teamsim.config import ConfigError, default_dict, load_config
from teamsim.configload import deep_merge
from teamsim.provenance import floor_area_m2, provenance
from teamsim.simulation import Simulation


def _config_dict(path: str | None) -> dict[str, Any]:
    data = default_dict()
    if path:
        data = deep_merge(data, json.loads(Path(path).read_text()))
    return data


def table(runs: int, workers: int, config: str | None) -> dict[str, Any]:
    """Our table 2.6 over seeds 1..runs (see ``report.table``)."""
    return report.table(runs, workers, _config_dict(config))


def ablations(runs: int, case: str, workers: int, config: str | None) -> dict[str, Any]:
    """The ablations over seeds 1..runs (see ``report.ablations``)."""
    return report.ablations(runs, case, workers, _config_dict(config))


def print_params(config: str | None) -> None:
    rows = provenance(_config_dict(config))
    for kind in ("paper", "derived", "invented", "unlisted"):
        mine = [r for r in rows if r["source"] == kind]
        if mine:
            print(f"{kind} ({len(mine)})")
        for r in mine:
            print(f"  {r['parameter']:<38} {json.dumps(r['value']):<14} {r['how']}")
    print(f"floor area by eq. 2.5: {floor_area_m2():.0f} m^2 of reachable floor")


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
    p_tab.add_argument("--runs", type=int, default=10)
    p_tab.add_argument("--json", action="store_true")
    p_tab.add_argument("--ablations", action="store_true", help="the ablation table instead")
    p_abl = sub.add_parser("ablations", help="the effect of losing a channel, jamming, smoke")
    p_abl.add_argument("--runs", type=int, default=10)
    p_abl.add_argument("--case", default="3", choices=("1", "2", "3"))
    p_abl.add_argument("--json", action="store_true")
    p_par = sub.add_parser("params", help="every parameter and where it comes from")
    p_par.add_argument("--json", action="store_true")
    p_tail = sub.add_parser("tail", help="where one run's time goes before its grid is complete")
    p_tail.add_argument("--case", default="1", choices=("1", "2", "3"))
    p_tail.add_argument("--seed", type=int, default=1)
    p_tail.add_argument("--window", type=float, default=800.0, help="s before the grid column")
    p_tail.add_argument("--json", action="store_true")
    for p in (p_run, p_tab, p_abl, p_par, p_tail):
        p.add_argument("--config", help="JSON file merged over the defaults")
    for p in (p_tab, p_abl):
        p.add_argument("--jobs", type=int, default=1, help="worker processes")
    args = parser.parse_args(argv)
    try:
        if args.cmd == "run":
            result = run_one(args.case, args.seed, args.out, args.config, args.replay_every)
            print(json.dumps({"metrics": result["metrics"], "end_reason": result["end_reason"],
                              "unreachable": result["unreachable"]}, indent=1))  # fmt: skip
        elif args.cmd == "tail":
            obj = tail.analyse(load_config(args.case, path=args.config), args.seed, args.window)
            print(json.dumps(obj)) if args.json else tail.print_tail(obj)
        elif args.cmd == "params":
            if args.json:
                rows = provenance(_config_dict(args.config))
                print(json.dumps({"parameters": rows, "floor_area_m2": floor_area_m2()}))
            else:
                print_params(args.config)
        elif args.cmd == "ablations" or args.ablations:
            obj = ablations(args.runs, getattr(args, "case", "3"), args.jobs, args.config)
            print(json.dumps(obj)) if args.json else report.print_ablations(obj)
        else:
            obj = table(args.runs, args.jobs, args.config)
            print(json.dumps(obj)) if args.json else report.print_table(obj)
    except (ConfigError, OSError, json.JSONDecodeError, ValueError) as exc:
        print(f"teamsim: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
