"""Paired difference of SA between two ``grounder_sa --out`` runs on the same held-out scenes.

Both runs must have met the same episodes (level, views, object split, seeds and targets); each episode's
SA difference is one pair, so a scene's difficulty, shared by both sides, cancels. Prints B − A: the mean, its
95 % paired-bootstrap interval, the sign-flip p-value, and how many episodes went each way; the same for the
share of (episode, view) pairs grounded by the minimal query.

    python -m benchmarks.diagnostics.grounder_sa --views 5 --objects novel-instance --episodes 100 --out a.json
    python -m benchmarks.diagnostics.grounder_sa --views 5 --objects novel-instance --episodes 100 \\
        --arg checkpoint=run/hifics.safetensors --out b.json
    python -m benchmarks.diagnostics.compare_sa a.json b.json
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from hifics_sim.bench.stats import figure_seed, paired_bootstrap_interval, sign_flip_p_value

MATCHED = ("level", "views", "objects", "episodes")


def _minimal(episode: dict) -> list[float]:
    rounds = episode["correct_round"] if isinstance(episode["correct_round"], list) else [episode["correct_round"]]
    return [1.0 if r == 0 else 0.0 for r in rounds]


def paired(a: dict, b: dict) -> dict:
    """B − A per episode for SA and for the minimal-query share, with interval and p-value."""
    differing = [key for key in MATCHED if a.get(key) != b.get(key)]
    if differing:
        raise ValueError(
            f"the runs differ in {differing}: {[a.get(k) for k in differing]} vs {[b.get(k) for k in differing]}"
        )
    if "per_episode" not in a or "per_episode" not in b:
        raise ValueError("both files must come from benchmarks.diagnostics.grounder_sa --out (they hold per_episode)")
    for x, y in zip(a["per_episode"], b["per_episode"], strict=True):
        if (x["seed"], x["target"]) != (y["seed"], y["target"]):
            raise ValueError(
                f"episode {x['seed']}: targets {x['target']!r} and {y['target']!r} differ; not the same scenes"
            )
    figures = {}
    for name, value in (("sa", lambda e: [e["sa"]]), ("minimal_query_share", _minimal)):
        diffs = np.array(
            [np.mean(value(y)) - np.mean(value(x)) for x, y in zip(a["per_episode"], b["per_episode"], strict=True)]
        )
        seed = figure_seed("compare_sa", name, a["objects"], a["level"])
        low, high = paired_bootstrap_interval(diffs, seed)
        figures[name] = {
            "a": float(np.mean([np.mean(value(x)) for x in a["per_episode"]])),
            "b": float(np.mean([np.mean(value(y)) for y in b["per_episode"]])),
            "b_minus_a": float(diffs.mean()),
            "interval_95": [float(low), float(high)],
            "p": sign_flip_p_value(diffs, seed),
            "b_better": int((diffs > 0).sum()),
            "b_worse": int((diffs < 0).sum()),
            "same": int((diffs == 0).sum()),
        }
    return figures


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("a", type=Path, help="grounder_sa --out file of the reference run")
    parser.add_argument("b", type=Path, help="grounder_sa --out file of the run compared with it")
    args = parser.parse_args()
    a, b = (json.loads(path.read_text()) for path in (args.a, args.b))
    print(json.dumps({"a": str(args.a), "b": str(args.b), "objects": a["objects"], **paired(a, b)}, indent=1))


if __name__ == "__main__":
    main()
