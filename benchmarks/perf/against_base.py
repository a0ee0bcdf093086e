"""The same ``hifics-bench`` run with the code of a base commit and with this tree, back to back, and whether
they wrote the same records.

Each side runs ``hifics-bench`` as a subprocess with ``PYTHONPATH`` set to its tree (the base: a worktree of
the commit, e.g. ``git worktree add /tmp/base 79c23d3``), into ``OUT/base`` and ``OUT/new``, in the order
``--order`` gives. Prints each run's ``meta.execution.wall_s`` (summary.json), the sum of its episodes'
``episode_s`` and of their phases, and whether both runs hold the same records, every field but ``timings``
(and the one-off ``deterministic`` check's flag compared too). ``--compare-only`` reads two existing runs.

    python -m benchmarks.perf.against_base --base /tmp/base --out /tmp/x -- --protocol paper --episodes-per-cell 1
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

from hifics_sim.bench import read_results
from hifics_sim.bench.plan import record_key

PHASES = ("reset_s", "ground_s", "predict_s", "plan_s", "grasp_s", "episode_s")
HERE = Path(__file__).resolve().parents[2]  # this tree's root


def run(tree: Path, out: Path, bench_args: list[str]) -> None:
    environment = {**os.environ, "PYTHONPATH": str(tree)}
    command = [sys.executable, "-m", "hifics_sim.bench.cli", *bench_args, "--out", str(out)]
    print(f"$ PYTHONPATH={tree} {' '.join(command[1:])}", flush=True)
    # Run from the tree itself: ``python -m`` puts the working folder first on sys.path, ahead of PYTHONPATH,
    # so run from this tree's root the "base" would import this tree's code.
    subprocess.run(command, env=environment, cwd=tree, check=True, stdout=subprocess.DEVNULL)


def without_timings(record: dict[str, Any]) -> dict[str, Any]:
    return {key: value for key, value in record.items() if key != "timings"}


def report(folders: dict[str, Path]) -> None:
    records = {side: read_results(folder / "results.jsonl", repair=False) for side, folder in folders.items()}
    for side, folder in folders.items():
        meta = json.loads((folder / "summary.json").read_text())["meta"]
        wall = meta["execution"]["wall_s"]
        sums = {phase: sum(r["timings"].get(phase, 0.0) for r in records[side]) for phase in PHASES}
        # The commit the run's code came from (its summary says): the check that each side ran its own tree.
        print(
            f"{side} (code of {meta.get('git_commit') or 'unknown'}): {len(records[side])} episodes, wall_s {wall:.1f}; sums: "
            + ", ".join(f"{p} {s:.1f}" for p, s in sums.items())
        )
    base, new = ({record_key(r): without_timings(r) for r in records[side]} for side in folders)
    differing = sorted(key for key in base.keys() & new.keys() if base[key] != new[key])
    print(
        f"same records, timings aside: {base == new} ({len(differing)} differ, {len(base.keys() ^ new.keys())} in one run only)"
    )
    for key in differing[:5]:
        fields = sorted(f for f in base[key].keys() | new[key].keys() if base[key].get(f) != new[key].get(f))
        print(f"  {key}: {fields}")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--base", type=Path, help="the base commit's tree (a git worktree)")
    parser.add_argument("--out", type=Path, required=True, help="the runs go to OUT/base and OUT/new")
    parser.add_argument("--order", choices=("base-first", "new-first"), default="base-first")
    parser.add_argument("--compare-only", action="store_true", help="compare OUT/base and OUT/new as they are")
    parser.add_argument("bench_args", nargs="*", help="hifics-bench's arguments (after --)")
    args = parser.parse_args(argv)
    folders = {"base": args.out / "base", "new": args.out / "new"}
    if not args.compare_only:
        if args.base is None:
            parser.error("--base is required unless --compare-only")
        trees = {"base": args.base.resolve(), "new": HERE}
        for side in ("base", "new") if args.order == "base-first" else ("new", "base"):
            run(trees[side], folders[side], args.bench_args)
    report(folders)


if __name__ == "__main__":
    main()
