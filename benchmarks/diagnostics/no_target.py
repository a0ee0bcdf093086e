"""No-target accuracy of the oracle and of a grounder that always returns a mask, through ``hifics-bench``.

Runs ``run_benchmark`` (the code path ``hifics-bench --absent-share`` runs) with ``absent_share=1`` (every scene
also gets a request for an object that is not there) in both phrasings, for the oracle (its target mask is empty
for an absent target, so it should say "not there" every time) and ``AlwaysMaskGrounder`` (every object
standing on the table, whatever the query: it never does, and its grasps are false ones). Prints each
grounder's no-target accuracy and false-grasp rate, overall and per phrasing, and its SA/GA on the present
targets of the same scenes.

    python -m benchmarks.diagnostics.no_target                      # 1 episode per cell, levels 1-3, 1 view
    python -m benchmarks.diagnostics.no_target --episodes-per-cell 2 --out /tmp/no_target
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

import numpy as np

from hifics_sim.bench import BenchConfig, Execution, run_benchmark

ALWAYS_MASK = "benchmarks.diagnostics.no_target:AlwaysMaskGrounder"


class AlwaysMaskGrounder:
    """Never says "not there": whatever the query, every pixel that stands above the table (depth at
    least 2 cm nearer than the image's median, the table's), so the planner grasps some object."""

    def predict(self, rgb, query, depth=None, camera=None):
        if depth is None:
            raise ValueError("AlwaysMaskGrounder needs the depth image")
        return (depth > 0) & (depth < np.median(depth[depth > 0]) - 0.02)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes-per-cell", type=int, default=1)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", type=Path, default=None, help="keep the run folder here (default: a temporary one)")
    args = parser.parse_args()
    config = BenchConfig(
        grounders=("oracle", ALWAYS_MASK),
        objects=("seen",),
        episodes_per_cell=args.episodes_per_cell,
        image_size=(320, 240),
        phrasings=("seen", "novel"),
        absent_share=1.0,
    )
    with tempfile.TemporaryDirectory() as folder:
        out = args.out or Path(folder)
        out.mkdir(parents=True, exist_ok=True)
        summary = run_benchmark(config, out, Execution(workers=args.workers), progress=False)
    figures = {
        name: {
            "no_target": summary[name]["no_target"],
            "present_sa": summary[name]["overall"]["sa"],
            "present_ga": summary[name]["overall"]["ga"],
            "present_episodes": summary[name]["overall"]["episodes"],
        }
        for name in config.grounders
    }
    print(json.dumps(figures, indent=1))


if __name__ == "__main__":
    main()
