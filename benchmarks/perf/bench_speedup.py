"""Wall time of the same hifics-bench episodes with 1 worker and with 2 workers, and the speedup.

Each run goes into a fresh temporary folder; the time is the episode phase of ``run_benchmark``
(workers' setup included, the one-off grounder check in this process not). Beside the wall time
it prints the CPU seconds of the workers and of the supervisor: "cores used" = worker CPU / wall
shows how much of the machine the run got, which on a shared machine explains a low speedup.
The script also checks that both runs scored every episode the same.

    python -m benchmarks.perf.bench_speedup --levels 1 --episodes-per-cell 2
"""

from __future__ import annotations

import argparse
import resource
import tempfile
from pathlib import Path

from hifics_sim.bench import BenchConfig, Execution, read_results, resolve_grounders, run_benchmark


def cpu_seconds(who: int) -> float:
    usage = resource.getrusage(who)
    return usage.ru_utime + usage.ru_stime


def timed_run(config: BenchConfig, workers: int) -> tuple[float, dict]:
    """Run ``config`` with ``workers``; print its times; return the wall time and the outcomes."""
    own, children = cpu_seconds(resource.RUSAGE_SELF), cpu_seconds(resource.RUSAGE_CHILDREN)
    with tempfile.TemporaryDirectory() as folder:
        summary = run_benchmark(config, Path(folder), Execution(workers=workers), progress=False)
        outcomes = {
            (r["grounder"], r["level"], r["category"], r["index"]): (r["sa"], r["ga"], r["failure"])
            for r in read_results(Path(folder) / "results.jsonl")
        }
    wall = summary["meta"]["execution"]["wall_s"]
    # Finished worker processes are joined, so their CPU time is in RUSAGE_CHILDREN.
    worker_cpu = cpu_seconds(resource.RUSAGE_CHILDREN) - children
    supervisor_cpu = cpu_seconds(resource.RUSAGE_SELF) - own
    print(
        f"workers {workers}: {wall:6.1f} s wall; worker CPU {worker_cpu:6.1f} s (cores used {worker_cpu / wall:.2f}); "
        f"supervisor CPU {supervisor_cpu:.1f} s (reports and plots included)"
    )
    return wall, outcomes


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--grounder", nargs="+", default=["oracle"])
    parser.add_argument("--levels", type=int, nargs="+", default=[1])
    parser.add_argument("--episodes-per-cell", type=int, default=2)
    parser.add_argument("--image-size", type=int, nargs=2, default=[640, 480], metavar=("W", "H"))
    parser.add_argument("--max-workers", type=int, default=2, help="compare 1 worker against this many")
    args = parser.parse_args(argv)
    config = BenchConfig(
        grounders=resolve_grounders(args.grounder),
        levels=tuple(args.levels),
        episodes_per_cell=args.episodes_per_cell,
        image_size=tuple(args.image_size),
    )
    episodes = len(config.grounders) * len(config.levels) * len(config.categories) * config.episodes_per_cell
    print(
        f"{episodes} episodes of {', '.join(config.grounders)}, levels {list(config.levels)}, {config.image_size[0]}x{config.image_size[1]}"
    )
    serial_s, serial = timed_run(config, 1)
    parallel_s, parallel = timed_run(config, args.max_workers)
    print(f"speedup: {serial_s / parallel_s:.2f}x; same outcomes: {serial == parallel}")


if __name__ == "__main__":
    main()
