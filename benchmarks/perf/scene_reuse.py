"""The same hifics-bench episodes with scene reuse off and on: ``reset_s`` per episode and episodes/s.

With reuse (``Execution(reuse_scenes=True)``, the default) a worker runs every grounder and planner
of a scene back to back and its env restores the scene after the first episode built it; off, every
episode samples, settles and renders its scene again. The default workload is paper-protocol-like:
level 3, 5 views, 640x480, oracle and hifics-sim, one worker, a few scenes. Episodes/s is given
twice: over the episodes' own time (``episode_s``, what reuse changes) and over the run's wall time
(worker setup included). The script also checks that both runs wrote the same records, timings aside.

    python -m benchmarks.perf.scene_reuse --categories fruit "soda can" "food container" "spray bottle"
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hifics_sim.bench import BenchConfig, Execution, read_results, resolve_grounders, run_benchmark
from hifics_sim.bench.plan import record_key
from hifics_sim.bench.runner import episode_label


@dataclass(frozen=True)
class Run:
    wall_s: float
    records: list[dict[str, Any]]  # in the order they finished

    def episodes_per_s(self) -> float:
        return len(self.records) / sum(r["timings"]["episode_s"] for r in self.records)

    def reset_s(self) -> list[float]:
        return [r["timings"]["reset_s"] for r in self.records]


def timed_run(config: BenchConfig, reuse: bool, workers: int) -> Run:
    with tempfile.TemporaryDirectory() as folder:
        execution = Execution(workers=workers, reuse_scenes=reuse)
        summary = run_benchmark(config, Path(folder), execution, progress=False)
        records = read_results(Path(folder) / "results.jsonl")
    if failed := [episode_label(r) for r in records if r["error"] is not None]:
        raise SystemExit(f"episodes failed, so their times measure nothing: {failed}")
    return Run(summary["meta"]["execution"]["wall_s"], records)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--grounder", nargs="+", default=["oracle", "hifics-sim"])
    parser.add_argument("--level", type=int, default=3)
    parser.add_argument("--views", type=int, default=5)
    parser.add_argument("--categories", nargs="+", default=["fruit", "soda can", "food container"])
    parser.add_argument("--episodes-per-cell", type=int, default=1)
    parser.add_argument("--image-size", type=int, nargs=2, default=[640, 480], metavar=("W", "H"))
    parser.add_argument("--workers", type=int, default=1)
    args = parser.parse_args(argv)
    config = BenchConfig(
        grounders=resolve_grounders(args.grounder),
        objects=("seen",),
        levels=(args.level,),
        categories=tuple(args.categories),
        episodes_per_cell=args.episodes_per_cell,
        views=args.views,
        image_size=tuple(args.image_size),
    )
    scenes = len(config.categories) * config.episodes_per_cell
    print(
        f"{scenes} scenes x {len(config.grounders)} grounders ({', '.join(config.grounders)}), level {args.level}, "
        f"{args.views} views, {args.image_size[0]}x{args.image_size[1]}, {args.workers} worker(s)"
    )
    runs = {reuse: timed_run(config, reuse, args.workers) for reuse in (False, True)}
    off = {record_key(r): r for r in runs[False].records}
    width = max(len(episode_label(r)) for r in runs[True].records)
    print(f"\n{'episode (in the order reuse ran them)':<{width}} {'reset_s off':>11} {'reset_s on':>11}")
    for record in runs[True].records:
        reference = off[record_key(record)]
        print(
            f"{episode_label(record):<{width}} {reference['timings']['reset_s']:11.3f} {record['timings']['reset_s']:11.3f}"
        )
    print()
    for reuse, run in runs.items():
        print(
            # the median too: a worker's first 5-view reset also solves the views' IK (seconds)
            f"reuse {'on ' if reuse else 'off'}: reset_s mean {statistics.fmean(run.reset_s()):.3f}, "
            f"median {statistics.median(run.reset_s()):.3f}; "
            f"{run.episodes_per_s():.3f} episodes/s over episode time, "
            f"{len(run.records) / run.wall_s:.3f} over the run's {run.wall_s:.1f} s wall (setup included)"
        )
    print(f"speedup (episode time): {runs[True].episodes_per_s() / runs[False].episodes_per_s():.2f}x")

    def strip(record: dict[str, Any]) -> dict[str, Any]:
        return {key: value for key, value in record.items() if key != "timings"}

    same = all(strip(record) == strip(off[record_key(record)]) for record in runs[True].records)
    print(f"same records, timings aside: {same and len(off) == len(runs[True].records)}")


if __name__ == "__main__":
    main()
