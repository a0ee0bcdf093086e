"""Per-episode spread of SA and GA in a finished hifics-bench run, the episodes per cell that bring
Ov-SA and Ov-GA to the paper protocol's targets (±3 / ±5 points), and what such a run would take.

The time is extrapolated from the measured run: its wall time per episode (the run's grounder mix
and workers, setup included) times the episodes of a run at the derived count, per cell, for the
same grounders, splits and cells. Reads the folder only.

    hifics-bench --grounder oracle hifics-sim --views 5 --episodes-per-cell 2 --out /tmp/bench_v5
    python -m benchmarks.diagnostics.episodes_needed /tmp/bench_v5
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from hifics_sim.bench.plan import GA_HALF_WIDTH_TARGET, SA_HALF_WIDTH_TARGET
from hifics_sim.bench.results import read_results
from hifics_sim.bench.stats import episodes_for_half_width


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("run", type=Path, help="a finished hifics-bench output folder")
    args = parser.parse_args()
    config = json.loads((args.run / "config.json").read_text())
    records = read_results(args.run / "results.jsonl", repair=False)
    cells = len(config["objects"]) * len(config["levels"]) * len(config["categories"])
    targets = {"sa": SA_HALF_WIDTH_TARGET, "ga": GA_HALF_WIDTH_TARGET}
    print(
        f"{args.run}: {len(records)} episodes, {config['views']} view(s), {cells} cells (splits x levels x categories)"
    )
    per_cell = {}
    for grounder in config["grounders"]:
        mine = [r for r in records if r["grounder"] == grounder]
        print(f"{grounder}: {len(mine)} episodes")
        for split in ["all", *config["objects"]]:
            part = mine if split == "all" else [r for r in mine if r["split"] == split]
            stds = {metric: float(np.std([r[metric] for r in part], ddof=1)) for metric in targets}
            means = {metric: float(np.mean([r[metric] for r in part])) for metric in targets}
            print(
                f"  {split:>14}: SA {means['sa']:5.1f} std {stds['sa']:4.1f}   GA {means['ga']:5.1f} std {stds['ga']:4.1f}"
            )
            if split == "all":
                needed = {metric: episodes_for_half_width(stds[metric], targets[metric]) for metric in targets}
                per_cell[grounder] = max(-(-n // cells) for n in needed.values())
                print(
                    f"  {'':>14}  Ov-SA ±{targets['sa']:g} needs {needed['sa']} episodes ({-(-needed['sa'] // cells)} "
                    f"per cell), Ov-GA ±{targets['ga']:g} needs {needed['ga']} ({-(-needed['ga'] // cells)} per cell)"
                )
    summary_path = args.run / "summary.json"
    if summary_path.exists():
        execution = json.loads(summary_path.read_text())["meta"]["execution"]
        if execution["episodes_run"]:
            per_episode = execution["wall_s"] / execution["episodes_run"]
            count = max(per_cell.values())
            total = count * cells * len(config["grounders"])
            print(
                f"wall {execution['wall_s']:.0f} s for {execution['episodes_run']} episodes with "
                f"{execution['workers']} workers: {per_episode:.2f} s per episode; at {count} per cell, "
                f"{total} episodes would take about {total * per_episode / 60:.1f} min"
            )


if __name__ == "__main__":
    main()
