"""A benchmark run end to end: check the output folder, run the missing episodes, write the reports.

DIR/config.json pins the run's config; DIR/results.jsonl gets one line per finished episode,
written by this process only (append, flush, fsync), so a run killed at any moment loses at most
the episodes in flight and ``resume=True`` runs exactly those that are missing. summary.json,
table.md and plots/ are recomputed from results.jsonl alone. A failed episode also gets one line on
the console and its full traceback in DIR/errors.log (appended, flushed as it comes).
"""

from __future__ import annotations

import json
import os
import re
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from grasping.planners import DEFAULT_PLANNER
from hifics_sim.bench.plan import (
    DEFAULT_GROUNDERS,
    NOMINAL_LABEL,
    BenchConfig,
    config_differences,
    plan_episodes,
    record_key,
)
from hifics_sim.bench.plots import write_plots
from hifics_sim.bench.pool import LocalWorker, RayWorker, supervise
from hifics_sim.bench.summary import build_summary, collect_meta
from hifics_sim.bench.tables import table_markdown

BACKENDS = ("local", "ray")
CONFIG_FILE, RESULTS_FILE, SUMMARY_FILE, TABLE_FILE = "config.json", "results.jsonl", "summary.json", "table.md"
ERRORS_FILE = "errors.log"


class BenchError(ValueError):
    """A problem with the user's request (grounder, output folder, resume), said in words."""


@dataclass(frozen=True)
class Execution:
    """How a run executes; none of it changes an episode's outcome."""

    workers: int | None = None  # None: min(2, CPUs) locally, the cluster's CPUs with Ray
    backend: str = "local"
    timeout_s: float = 300.0  # per episode, after the worker's setup
    video: int = 0  # clips of the first ``video`` episodes of each grounder

    def __post_init__(self) -> None:
        if self.workers is not None and (not isinstance(self.workers, int) or self.workers < 1):
            raise ValueError(f"workers must be a positive integer, got {self.workers!r}")
        if self.backend not in BACKENDS:
            raise ValueError(f"backend must be one of {BACKENDS}, got {self.backend!r}")
        if not self.timeout_s > 0:
            raise ValueError(f"timeout_s must be positive, got {self.timeout_s!r}")
        if not isinstance(self.video, int) or self.video < 0:
            raise ValueError(f"video must be a non-negative integer, got {self.video!r}")


def resolve_grounders(names: Sequence[str] | None) -> tuple[str, ...]:
    """The run's grounders, each loaded once here so a bad name or missing weights fail before any episode.

    ``None`` means the defaults: those of ``DEFAULT_GROUNDERS`` that are registered and load.
    """
    from grounding import available_grounders, load_grounder

    registered = available_grounders()
    if names is None:
        chosen = []
        for name in (n for n in DEFAULT_GROUNDERS if n in registered):
            try:
                load_grounder(name)
            except Exception as error:  # a default without its weights is skipped, not fatal
                print(f"hifics-bench: skipping default grounder {name!r}: {error}", file=sys.stderr)
                continue
            chosen.append(name)
        return tuple(chosen)
    for name in names:
        if name not in registered and ":" not in name:
            raise BenchError(
                f"unknown grounder {name!r}; registered: {', '.join(registered)} "
                "(or give a plug-in as 'package.module:ClassName')"
            )
        try:
            load_grounder(name)
        except Exception as error:
            raise BenchError(f"grounder {name!r} could not be loaded: {error}") from error
    return tuple(names)


def resolve_grasp_planners(names: Sequence[str] | None) -> tuple[str, ...]:
    """The run's grasp planners (default: the built-in one), each built once here so a bad name or a
    missing optional dependency fails before any episode."""
    from grasping.planners import load_grasp_planner

    if names is None:
        return (DEFAULT_PLANNER,)
    for name in names:
        try:
            load_grasp_planner(name)
        except Exception as error:
            raise BenchError(f"grasp planner {name!r} could not be loaded: {error}") from error
    return tuple(names)


def read_results(path: Path, repair: bool = True) -> list[dict[str, Any]]:
    """The records in results.jsonl; a last line cut short by a kill is dropped (and, with ``repair``,
    cut from the file, so that appending resumes on a line of its own)."""
    if not path.exists():
        return []
    data = path.read_bytes()
    complete = data[: data.rfind(b"\n") + 1]
    if repair and len(complete) != len(data):
        with path.open("r+b") as handle:
            handle.truncate(len(complete))
    records = []
    for number, line in enumerate(complete.decode().splitlines(), start=1):
        try:
            records.append(json.loads(line))
        except json.JSONDecodeError as error:
            raise BenchError(f"{path}: line {number} is not valid JSON ({error}); the file is damaged") from error
    return records


def prepare_output(out: Path, config: BenchConfig, resume: bool) -> list[dict[str, Any]]:
    """Make ``out`` ready for ``config``; return the records already there (only with ``resume``)."""
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".write-test"
        probe.write_text("")
        probe.unlink()
    except OSError as error:
        raise BenchError(f"cannot write to the output folder {str(out)!r}: {error}") from error
    config_path = out / CONFIG_FILE
    if not config_path.exists():
        if any(out.iterdir()):
            raise BenchError(f"output folder {str(out)!r} is not empty and holds no benchmark run; choose a new folder")
        config_path.write_text(json.dumps(config.to_json(), indent=2) + "\n")
        return []
    if not resume:
        raise BenchError(
            f"output folder {str(out)!r} already holds a run; pass --resume to continue it, or choose a new folder"
        )
    try:
        previous = BenchConfig.from_json(json.loads(config_path.read_text()))
    except (ValueError, TypeError) as error:
        raise BenchError(f"{config_path} is not a benchmark config: {error}") from error
    differences = config_differences(previous, config)
    if differences:
        raise BenchError(
            f"--resume: the run in {str(out)!r} has a different config ({'; '.join(differences)}); "
            "repeat its settings or choose a new folder"
        )
    return read_results(out / RESULTS_FILE)


def run_benchmark(
    config: BenchConfig, out: Path, execution: Execution = Execution(), resume: bool = False, progress: bool = True
) -> dict[str, Any]:
    """Run the episodes of ``config`` missing from ``out``, then write summary.json, table.md, plots/."""
    from tqdm import tqdm

    out = Path(out)
    if execution.backend == "ray":
        _require_ray()
    done = prepare_output(out, config, resume)
    episodes = plan_episodes(config)
    planned = {episode.key for episode in episodes}
    done = [record for record in done if record_key(record) in planned]
    finished = {record_key(record) for record in done}
    todo = [episode for episode in episodes if episode.key not in finished]
    video_keys = frozenset(
        episode.key
        for grounder in config.grounders
        for planner in config.grasp_planners
        for episode in [e for e in episodes if (e.grounder, e.planner) == (grounder, planner)][: execution.video]
    )
    sa_total, ga_total = sum(r["sa"] for r in done), sum(r["ga"] for r in done)
    errors, count = sum(r["error"] is not None for r in done), len(done)
    bar = tqdm(total=len(episodes), initial=len(done), desc="hifics-bench", unit="ep", disable=not progress)
    start = time.perf_counter()
    with (out / RESULTS_FILE).open("a") as results, (out / ERRORS_FILE).open("a") as error_log:

        def on_result(record: dict[str, Any], clip: bytes | None, details: str) -> None:
            nonlocal sa_total, ga_total, errors, count
            results.write(json.dumps(record, sort_keys=True) + "\n")
            results.flush()
            os.fsync(results.fileno())
            if record["error"] is not None:
                # The console gets one line per failure (a traceback each would bury the progress);
                # the traceback goes to errors.log, flushed now so a crash of this process keeps it.
                stamp = time.strftime("%Y-%m-%d %H:%M:%S")
                error_log.write(f"=== {stamp} {episode_label(record)}: {record['error_type']} ===\n")
                error_log.write((details or record["error"]).rstrip("\n") + "\n\n")
                error_log.flush()
                bar.write(f"hifics-bench: episode failed: {episode_label(record)}: {record['error']}", file=sys.stderr)
            if clip is not None:
                (out / "videos").mkdir(exist_ok=True)
                (out / "videos" / clip_name(record)).write_bytes(clip)
            sa_total, ga_total = sa_total + record["sa"], ga_total + record["ga"]
            errors += record["error"] is not None
            count += 1
            bar.set_postfix_str(f"SA {sa_total / count:.1f}  GA {ga_total / count:.1f}  errors {errors}", refresh=False)
            bar.update()

        workers = _run(todo, config, execution, video_keys, on_result)
    bar.close()
    run_info = {
        "backend": execution.backend,
        "workers": workers,
        "timeout_s": execution.timeout_s,
        "episodes_run": len(todo),
        "wall_s": time.perf_counter() - start,
    }
    return write_reports(out, config, run_info)


def write_reports(out: Path, config: BenchConfig, execution: dict[str, Any]) -> dict[str, Any]:
    """summary.json, table.md and plots/ from results.jsonl; returns the summary."""
    records = planned_records(read_results(out / RESULTS_FILE), config)
    summary = build_summary(records, config, collect_meta(config, execution))
    _write_atomic(out / SUMMARY_FILE, json.dumps(summary, indent=2) + "\n")
    _write_atomic(out / TABLE_FILE, table_markdown(summary))
    write_plots(summary, out / "plots")
    return summary


def planned_records(records: list[dict[str, Any]], config: BenchConfig) -> list[dict[str, Any]]:
    """The records of the config's episodes, one each: a hand-edited file may hold others, or repeats
    (the first one wins)."""
    planned = {episode.key for episode in plan_episodes(config)}
    kept: dict[tuple, dict[str, Any]] = {}
    for record in records:
        if record_key(record) in planned:
            kept.setdefault(record_key(record), record)
    return list(kept.values())


def episode_label(record: dict[str, Any]) -> str:
    """Which episode a record is, for people: grounder (+ planner), object split, level, category, index and seed."""
    conditions = record.get("conditions", NOMINAL_LABEL)
    planner = record.get("planner", DEFAULT_PLANNER)
    return (
        f"{record['grounder']}{'' if planner == DEFAULT_PLANNER else ' + ' + planner} {record['split']} level "
        f"{record['level']} {record['category']} #{record['index']} seed {record['seed']}"
        + ("" if conditions == NOMINAL_LABEL else f" [{conditions}]")
    )


def clip_name(record: dict[str, Any]) -> str:
    grounder = re.sub(r"[^A-Za-z0-9_-]+", "_", record["grounder"])
    planner = record.get("planner", DEFAULT_PLANNER)
    if planner != DEFAULT_PLANNER:
        grounder += "_" + re.sub(r"[^A-Za-z0-9_-]+", "_", planner)
    category = record["category"].replace(" ", "_")
    conditions = record.get("conditions", NOMINAL_LABEL)
    if conditions != NOMINAL_LABEL:
        grounder += "_" + re.sub(r"[^A-Za-z0-9_-]+", "_", conditions)
    return f"{grounder}_{record['split']}_L{record['level']}_{category}_{record['index']}.gif"


def _run(todo, config: BenchConfig, execution: Execution, video_keys: frozenset, on_result) -> int:
    """Execute ``todo`` on the chosen backend; returns the number of workers used."""
    if not todo:
        return 0
    packs = tuple(folder for folder, _ in config.object_packs)
    if execution.backend == "local":
        workers = execution.workers or min(2, os.cpu_count() or 1)
        threads = max(1, (os.cpu_count() or 1) // workers)
        supervise(
            todo,
            lambda: LocalWorker(config.views, config.image_size, threads, packs),
            workers,
            config.views,
            execution.timeout_s,
            on_result,
            video_keys,
        )
        return workers
    ray = _require_ray()
    started_here = not ray.is_initialized()
    if started_here:
        # Joins the cluster named by RAY_ADDRESS, else one started on this machine, else starts a local one.
        ray.init(include_dashboard=False, log_to_driver=False)
    try:
        # Actors beyond the cluster's CPUs would wait unscheduled, so the pool is capped there.
        cpus = max(1, int(ray.cluster_resources().get("CPU", 1)))
        workers = min(execution.workers or cpus, cpus)
        supervise(
            todo,
            lambda: RayWorker(config.views, config.image_size, threads=1, object_packs=packs),
            workers,
            config.views,
            execution.timeout_s,
            on_result,
            video_keys,
        )
    finally:
        if started_here:
            ray.shutdown()
    return workers


def _require_ray():
    try:
        import ray
    except ImportError as error:
        raise BenchError("--backend ray needs Ray: pip install 'hifics-sim[ray]'") from error
    return ray


def _write_atomic(path: Path, text: str) -> None:
    partial = path.with_name(path.name + ".partial")
    partial.write_text(text)
    partial.replace(path)
