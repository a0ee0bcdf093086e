"""Wall time of the same hifics-bench episodes with 1 worker and with 2 workers, and the speedup.

Each run goes into a fresh temporary folder; the time is the episode phase of ``run_benchmark``
(workers' setup included, the one-off grounder check in this process not). The script also
checks that both runs scored every episode the same.

    python benchmarks/bench_speedup.py --levels 1 --episodes-per-cell 2
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from hifics_sim.bench import BenchConfig, Execution, read_results, resolve_grounders, run_benchmark


def timed_run(config: BenchConfig, workers: int) -> tuple[float, dict]:
    with tempfile.TemporaryDirectory() as folder:
        summary = run_benchmark(config, Path(folder), Execution(workers=workers), progress=False)
        outcomes = {
            (r["grounder"], r["level"], r["category"], r["index"]): (r["sa"], r["ga"], r["failure"])
            for r in read_results(Path(folder) / "results.jsonl")
        }
    return summary["meta"]["execution"]["wall_s"], outcomes


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--grounder", default="oracle")
    parser.add_argument("--levels", type=int, nargs="+", default=[1])
    parser.add_argument("--episodes-per-cell", type=int, default=2)
    parser.add_argument("--image-size", type=int, nargs=2, default=[640, 480], metavar=("W", "H"))
    parser.add_argument("--max-workers", type=int, default=2, help="compare 1 worker against this many")
    args = parser.parse_args(argv)
    config = BenchConfig(
        grounders=resolve_grounders([args.grounder]),
        levels=tuple(args.levels),
        episodes_per_cell=args.episodes_per_cell,
        image_size=tuple(args.image_size),
    )
    episodes = len(config.levels) * len(config.categories) * config.episodes_per_cell
    print(
        f"{episodes} episodes of {args.grounder!r}, levels {list(config.levels)}, {config.image_size[0]}x{config.image_size[1]}"
    )
    serial_s, serial = timed_run(config, 1)
    print(f"workers 1: {serial_s:6.1f} s  ({serial_s / episodes:.2f} s/episode)")
    parallel_s, parallel = timed_run(config, args.max_workers)
    print(f"workers {args.max_workers}: {parallel_s:6.1f} s  ({parallel_s / episodes:.2f} s/episode)")
    print(f"speedup: {serial_s / parallel_s:.2f}x; same outcomes: {serial == parallel}")


if __name__ == "__main__":
    main()
