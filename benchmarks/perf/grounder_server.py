"""Memory and throughput of hifics-bench with a copy of the grounder in every worker against one grounder server.

Each view count runs the same episodes with per-worker copies (``grounder_server=False``) and with the
server (``True``), ``--repeats`` times each in alternating order. Memory: a thread samples the RSS (and PSS, which splits shared pages among
the processes that map them) of every worker and server process of the run, and the peak of their
sum is reported with each process's own peak. Throughput: wall time of the episode phase (setup
included) and the steady rate, workers / mean episode time, which leaves setup out. The script also
checks that both settings scored every episode the same, and compares their medians.

    python -m benchmarks.perf.grounder_server --views 1 5 --episodes-per-cell 3 --repeats 2
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import threading
from pathlib import Path

from hifics_sim.bench import BenchConfig, Execution, read_results, run_benchmark
from hifics_sim.bench import server as server_module

SAMPLE_INTERVAL_S = 0.25
SERVER_PIDS: set[int] = set()


def _track_server_pids() -> None:
    """Note each grounder server's pid as it starts, so the report can tell it from the workers."""
    start = server_module.GrounderServer._spawn

    def spawn(self, previous):
        start(self, previous)
        SERVER_PIDS.add(self.pid)

    server_module.GrounderServer._spawn = spawn


def _children(parent: int) -> list[int]:
    """The run's worker and server processes: spawned children of ``parent``, not multiprocessing's tracker."""
    pids = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            stat = Path(f"/proc/{entry}/stat").read_text()
            command = Path(f"/proc/{entry}/cmdline").read_bytes()
        except OSError:  # ended meanwhile
            continue
        ppid = int(stat.rsplit(")", 1)[1].split()[1])
        if ppid == parent and b"spawn_main" in command and b"resource_tracker" not in command:
            pids.append(int(entry))
    return pids


def _memory_mib(pid: int) -> tuple[float, float]:
    """(RSS, PSS) of ``pid`` in MiB; (0, 0) if it has ended."""
    try:
        rss = next(line for line in Path(f"/proc/{pid}/status").read_text().splitlines() if line.startswith("VmRSS:"))
        pss = next(
            line for line in Path(f"/proc/{pid}/smaps_rollup").read_text().splitlines() if line.startswith("Pss:")
        )
    except (OSError, StopIteration):
        return 0.0, 0.0
    return int(rss.split()[1]) / 1024, int(pss.split()[1]) / 1024


class MemorySampler:
    """Peak summed RSS and PSS of the run's processes, and each process's peak RSS, sampled in a thread."""

    def __init__(self) -> None:
        self.peak_rss = self.peak_pss = 0.0
        self.per_process: dict[int, float] = {}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._sample, daemon=True)

    def __enter__(self) -> MemorySampler:
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join()

    def _sample(self) -> None:
        while not self._stop.wait(SAMPLE_INTERVAL_S):
            sizes = {pid: _memory_mib(pid) for pid in _children(os.getpid())}
            self.peak_rss = max(self.peak_rss, sum(rss for rss, _ in sizes.values()))
            self.peak_pss = max(self.peak_pss, sum(pss for _, pss in sizes.values()))
            for pid, (rss, _) in sizes.items():
                self.per_process[pid] = max(self.per_process.get(pid, 0.0), rss)


def measured_run(config: BenchConfig, workers: int, served: bool) -> tuple[dict, dict]:
    """Run ``config``; its measurements and the outcome of every episode."""
    with tempfile.TemporaryDirectory() as folder, MemorySampler() as memory:
        execution = Execution(workers=workers, grounder_server=served)
        summary = run_benchmark(config, Path(folder), execution, progress=False)
        records = read_results(Path(folder) / "results.jsonl")
    errors = [r["error"] for r in records if r["error"] is not None]
    if errors:
        raise SystemExit(f"{len(errors)} episodes failed, e.g. {errors[0]}")
    episode_s = statistics.mean(r["timings"]["episode_s"] for r in records)
    servers = sorted(rss for pid, rss in memory.per_process.items() if pid in SERVER_PIDS)
    worker_rss = sorted((rss for pid, rss in memory.per_process.items() if pid not in SERVER_PIDS), reverse=True)
    facts = {
        "rss": memory.peak_rss,
        "pss": memory.peak_pss,
        "workers": worker_rss[:workers],  # a replaced worker would add a process; none is expected
        "server": servers,
        "wall_s": summary["meta"]["execution"]["wall_s"],
        "episode_s": episode_s,
        "rate": workers / episode_s,
        "predict_s": statistics.mean(r["timings"]["predict_s"] for r in records),
    }
    outcomes = {(r["level"], r["category"], r["index"]): (r["sa"], r["ga"], r["iou"]) for r in records}
    return facts, outcomes


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--grounder", default="hifics-sim")
    parser.add_argument("--views", type=int, nargs="+", default=[1, 5])
    parser.add_argument("--level", type=int, default=3)
    parser.add_argument("--categories", nargs="+", default=["fruit", "soda can"])
    parser.add_argument("--episodes-per-cell", type=int, default=3)
    parser.add_argument("--image-size", type=int, nargs=2, default=[640, 480], metavar=("W", "H"))
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=2, help="runs of each setting, in alternating order")
    args = parser.parse_args(argv)
    _track_server_pids()
    for views in args.views:
        config = BenchConfig(
            grounders=(args.grounder,),
            objects=("seen",),
            levels=(args.level,),
            categories=tuple(args.categories),
            episodes_per_cell=args.episodes_per_cell,
            views=views,
            image_size=tuple(args.image_size),
        )
        episodes = len(config.categories) * config.episodes_per_cell
        print(
            f"{args.grounder}, {views} view(s), level {args.level}, {episodes} episodes, "
            f"{config.image_size[0]}x{config.image_size[1]}, {args.workers} workers"
        )
        runs: dict[bool, list[dict]] = {False: [], True: []}
        outcomes: dict[bool, dict] = {}
        for repeat in range(args.repeats):
            # Alternating the order spreads the drift of a shared machine over both settings.
            for served in (False, True) if repeat % 2 == 0 else (True, False):
                facts, outcomes[served] = measured_run(config, args.workers, served)
                runs[served].append(facts)
                processes = " + ".join(f"{rss:.0f}" for rss in facts["workers"])
                if facts["server"]:
                    processes += " + server " + " + ".join(f"{rss:.0f}" for rss in facts["server"])
                print(
                    f"  {'server' if served else 'copies'}: peak RSS {facts['rss']:6.0f} MiB ({processes}), "
                    f"PSS {facts['pss']:6.0f} MiB; wall {facts['wall_s']:5.1f} s; episode {facts['episode_s']:5.2f} s "
                    f"(predict {facts['predict_s']:.2f} s) -> {facts['rate']:.3f} episodes/s",
                    flush=True,
                )
        median = {
            served: {
                key: statistics.median(run[key] for run in runs[served]) for key in ("rss", "pss", "rate", "wall_s")
            }
            for served in runs
        }
        copies, served = median[False], median[True]
        print(
            f"  median server / copies: RSS {served['rss']:.0f} / {copies['rss']:.0f} MiB = "
            f"{served['rss'] / copies['rss']:.2f}x (PSS {served['pss'] / copies['pss']:.2f}x); episodes/s "
            f"{served['rate']:.3f} / {copies['rate']:.3f} = {served['rate'] / copies['rate']:.2f}x; wall "
            f"{served['wall_s']:.1f} / {copies['wall_s']:.1f} s; same outcomes: {outcomes[False] == outcomes[True]}"
        )


if __name__ == "__main__":
    main()
