"""A benchmark run end to end: check the output folder, run the missing episodes, write the reports.

DIR/config.json pins the run's config; DIR/results.jsonl gets one line per finished episode,
written by this process only (append, flush, fsync), so a run killed at any moment loses at most
the episodes in flight and ``resume=True`` runs exactly those that are missing, and again those
that failed for a reason that is no score of the grounder's (``RERUN_ON_RESUME``: a timeout, a dead
worker, a stopped grounder) unless ``keep_failed``. summary.json, table.md and plots/ are
recomputed from results.jsonl alone. A failed episode also gets one line on the console and its
full traceback in DIR/errors.log (appended, flushed as it comes). A run holds DIR/.lock for its
whole length, so a second run on the same folder is refused. A write that fails (a full disk, a
read-only folder) ends the run with ``OutputWriteError``; what was written stays, for ``resume``.
"""

from __future__ import annotations

import contextlib
import json
import os
import sys
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from grasping.planners import DEFAULT_PLANNER
from hifics_sim.bench.episode_files import SAVE_EPISODES
from hifics_sim.bench.errors import BenchError, OutputWriteError
from hifics_sim.bench.language import episode_suffix
from hifics_sim.bench.plan import (
    DEFAULT_GROUNDERS,
    NOMINAL_LABEL,
    BenchConfig,
    Episode,
    agent_label,
    plan_episodes,
    record_key,
)
from hifics_sim.bench.plots import write_plots
from hifics_sim.bench.pool import LocalWorker, RayWorker, supervise
from hifics_sim.bench.report import write_report
from hifics_sim.bench.results import (
    CONFIG_FILE,
    EXECUTION_FILE,
    RERUN_ON_RESUME,
    RESULTS_FILE,
    make_writable_folder,
    planned_records,
    prepare_output,
    read_results,
    run_lock,
    write_atomic,
)
from hifics_sim.bench.resume import execution_settings
from hifics_sim.bench.server import DEFAULT_BATCH_SIZE, DEFAULT_MAX_WAIT_S, grounder_servers
from hifics_sim.bench.summary import build_summary, collect_meta, sort_records
from hifics_sim.bench.tables import table_markdown
from hifics_sim.bench.text import printable
from hifics_sim.bench.worker import STOPPED_ERROR, grounder_load_kwargs

BACKENDS = ("local", "ray")
SUMMARY_FILE, TABLE_FILE = "summary.json", "table.md"  # CONFIG_FILE and RESULTS_FILE: results.py
ERRORS_FILE = "errors.log"
VIDEO_FAILURES = "failures"  # Execution.video: record every episode, keep the clips of those that failed
DEFAULT_MAX_ERRORS = 10


@dataclass(frozen=True)
class Execution:
    """How a run executes; none of it changes an episode's outcome."""

    workers: int | None = None  # None: min(2, CPUs) locally, the cluster's CPUs with Ray
    backend: str = "local"
    timeout_s: float = 300.0  # per episode, after the worker's setup; also for loading each grounder here
    video: int | str = 0  # clips of the first ``video`` episodes of each grounder, or "failures": of the failed ones
    save_episodes: str = "failures"  # whose pictures the report's episode browser gets (SAVE_EPISODES)
    max_errors: int = DEFAULT_MAX_ERRORS  # stop a grounder after this many errors in a row; 0: never
    # Each worker's env restores the scene its last episode built when the next one is on the same
    # scene (HiFiCSGraspEnv(reuse_scenes=...)); False rebuilds every scene, to time or rule out reuse.
    reuse_scenes: bool = True
    # One process per model answering every worker in batches (hifics_sim.bench.server), local backend
    # only; None: on when the run's device is cuda, where per-worker copies would multiply GPU memory.
    grounder_server: bool | None = None
    batch_size: int = DEFAULT_BATCH_SIZE  # most images in one batch of a grounder server
    max_wait_ms: float = DEFAULT_MAX_WAIT_S * 1000  # how long a server waits for more requests to join a batch

    def __post_init__(self) -> None:
        if self.workers is not None and (not isinstance(self.workers, int) or self.workers < 1):
            raise ValueError(f"workers must be a positive integer, got {self.workers!r}")
        if self.backend not in BACKENDS:
            raise ValueError(f"backend must be one of {BACKENDS}, got {self.backend!r}")
        if not self.timeout_s > 0:
            raise ValueError(f"timeout_s must be positive, got {self.timeout_s!r}")
        if self.video != VIDEO_FAILURES and (not isinstance(self.video, int) or self.video < 0):
            raise ValueError(f"video must be a non-negative integer or {VIDEO_FAILURES!r}, got {self.video!r}")
        if self.save_episodes not in SAVE_EPISODES:
            raise ValueError(f"save_episodes must be one of {SAVE_EPISODES}, got {self.save_episodes!r}")
        if not isinstance(self.max_errors, int) or self.max_errors < 0:
            raise ValueError(f"max_errors must be a non-negative integer, got {self.max_errors!r}")
        if not isinstance(self.reuse_scenes, bool):
            raise ValueError(f"reuse_scenes must be True or False, got {self.reuse_scenes!r}")
        if self.grounder_server not in (None, True, False):
            raise ValueError(f"grounder_server must be True, False or None, got {self.grounder_server!r}")
        if self.grounder_server and self.backend != "local":
            raise ValueError("grounder_server: the grounder server runs with the local backend only, for now")
        if not isinstance(self.batch_size, int) or self.batch_size < 1:
            raise ValueError(f"batch_size must be a positive integer, got {self.batch_size!r}")
        if not self.max_wait_ms >= 0:
            raise ValueError(f"max_wait_ms must be non-negative, got {self.max_wait_ms!r}")


def resolve_grounders(
    names: Sequence[str] | None,
    timeout_s: float | None = None,
    grounder_args: tuple[tuple[str, str, str], ...] = (),
    device: str = "cpu",
) -> tuple[str, ...]:
    """The run's grounders, each loaded once here so a bad name or missing weights fail before any episode.

    Args:
        names: registered names or plug-ins 'package.module:ClassName'; ``None`` means the defaults:
            those of ``DEFAULT_GROUNDERS`` that are registered and load (one that ``grounder_args``
            names was asked for: it must load).
        timeout_s: how long loading one may take (``None``: no limit).
        grounder_args: (grounder, key, JSON value) keyword arguments, as ``BenchConfig.grounder_args``.
        device: where the grounders run, for those that take a ``device``.

    Returns:
        The names, in order.

    Raises:
        BenchError: a name is unknown, or a grounder raised or hung while loading.
    """
    from grounding import available_grounders

    registered = available_grounders()
    if names is None:
        configured = {name for name, _, _ in grounder_args}
        if unregistered := sorted(configured - set(registered)):
            raise BenchError(f"--grounder-arg names {unregistered}, which are not registered here")
        chosen = []
        for name in (n for n in DEFAULT_GROUNDERS if n in registered):
            try:
                _load_within(name, timeout_s, grounder_args, device)
            except Exception as error:
                if name in configured:
                    raise BenchError(
                        f"default grounder {name!r} could not be loaded with its --grounder-arg: {printable(str(error))}"
                    ) from error
                # a default without its weights is skipped, not fatal
                print(f"hifics-bench: skipping default grounder {name!r}: {printable(str(error))}", file=sys.stderr)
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
            _load_within(name, timeout_s, grounder_args, device)
        except Exception as error:
            raise BenchError(f"grounder {name!r} could not be loaded: {printable(str(error))}") from error
    return tuple(names)


def _load_within(name: str, timeout_s: float | None, grounder_args: tuple = (), device: str = "cpu") -> None:
    """Load grounder ``name`` once; TimeoutError if that takes over ``timeout_s`` (a constructor that hangs
    cannot be stopped in this process, so it is left behind in a daemon thread)."""
    from grounding import load_grounder

    failure: list[BaseException] = []

    def load() -> None:
        try:
            load_grounder(name, **grounder_load_kwargs(name, grounder_args, device))
        except BaseException as error:
            failure.append(error)

    thread = threading.Thread(target=load, name=f"load grounder {name}", daemon=True)
    thread.start()
    thread.join(timeout_s)
    if thread.is_alive():
        raise TimeoutError(f"loading it took over {timeout_s:g} s (--timeout); it hangs or is far too slow")
    if failure and isinstance(failure[0], Exception):
        raise failure[0]
    if failure:  # SystemExit, KeyboardInterrupt raised by the plug-in's own code: not the user's Ctrl-C here
        raise RuntimeError(f"its constructor raised {type(failure[0]).__name__}")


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
            raise BenchError(f"grasp planner {name!r} could not be loaded: {printable(str(error))}") from error
    return tuple(names)


def run_benchmark(
    config: BenchConfig,
    out: Path,
    execution: Execution = Execution(),
    resume: bool = False,
    progress: bool = True,
    keep_failed: bool = False,
) -> dict[str, Any]:
    """Run the episodes of ``config`` missing from ``out``, then write summary.json, table.md, plots/.

    Args:
        config: what to run.
        out: the run's folder: new or empty, or (with ``resume``) one holding a run of ``config``.
        execution: how to run it.
        resume: continue the run in ``out``.
        progress: show a progress bar.
        keep_failed: on ``resume``, keep the episodes that timed out, lost their worker or were not run
            (stopped grounder) instead of running them again.

    Returns:
        The summary (as summary.json).

    Raises:
        BenchError: the request is wrong (the folder, the resume, the object packs).
        OutputWriteError: a file of the run could not be written; what was written is kept.
    """
    out = Path(out)
    if execution.backend == "ray":
        _require_ray()
    _check_scene_objects(config)
    make_writable_folder(out)
    with run_lock(out):
        done = planned_records(prepare_output(out, config, resume), config)
        try:  # what a later ``--resume`` alone keeps of how this run ran (hifics_sim.bench.resume)
            write_atomic(out / EXECUTION_FILE, json.dumps(execution_settings(execution), indent=2) + "\n")
        except OSError as error:
            raise OutputWriteError(out, error) from None
        if not keep_failed:
            done = [record for record in done if record.get("error_type") not in RERUN_ON_RESUME]
        run_info = _run_missing(config, out, execution, done, progress)
        try:
            return write_reports(out, config, run_info)
        except OSError as error:
            raise OutputWriteError(out, error) from None


def _check_scene_objects(config: BenchConfig) -> None:
    """What every worker will build, checked once here: the packs with the catalog under the split rules."""
    from assets.packs import PackError, scene_objects

    try:
        scene_objects([folder for folder, _ in config.object_packs])
    except PackError as error:
        raise BenchError(str(error)) from error


def _run_missing(
    config: BenchConfig, out: Path, execution: Execution, done: list[dict[str, Any]], progress: bool
) -> dict[str, Any]:
    """Run the episodes of ``config`` that ``done`` lacks, appending their records; the run's execution facts."""
    from tqdm import tqdm

    episodes = plan_episodes(config)
    finished = {record_key(record) for record in done}
    todo = [episode for episode in episodes if episode.key not in finished]
    by_agent = {
        agent: [e for e in episodes if (e.grounder, e.planner) == agent]
        for agent in ((g, p) for g in config.grounders for p in config.grasp_planners)
    }
    first = len(episodes) if execution.video == VIDEO_FAILURES else execution.video
    video_keys = frozenset(e.key for part in by_agent.values() for e in part[:first])
    # Each agent's first episode predicts its first round twice (unless it ran before a resume).
    check_keys = frozenset(part[0].key for part in by_agent.values()) - finished
    sa_total, ga_total = sum(r["sa"] for r in done), sum(r["ga"] for r in done)
    errors, count = sum(r["error"] is not None for r in done), len(done)
    streaks: dict[tuple[str, str], int] = {}  # agent -> errors in a row, in the order they finish
    stopped: dict[tuple[str, str], str] = {}  # agent -> why its remaining episodes are not run
    bar = tqdm(total=len(episodes), initial=len(done), desc="hifics-bench", unit="ep", disable=not progress)
    start = time.perf_counter()
    try:
        results = (out / RESULTS_FILE).open("a")
        error_log = (out / ERRORS_FILE).open("a", errors="backslashreplace")
    except OSError as error:
        raise OutputWriteError(out, error) from None

    def on_result(record: dict[str, Any], files: dict[str, bytes], details: str) -> None:
        nonlocal sa_total, ga_total, errors, count
        agent = (record["grounder"], record["planner"])
        try:
            # The episode's pictures and clip first, each whole or not at all: a record is only written once
            # its files are, so a write that fails leaves the episode missing, and --resume runs it again.
            for name, content in files.items():
                (out / name).parent.mkdir(parents=True, exist_ok=True)
                write_atomic(out / name, content)
            results.write(json.dumps(record, sort_keys=True) + "\n")
            results.flush()
            os.fsync(results.fileno())
            if record["error"] is not None and record["error_type"] != STOPPED_ERROR:
                # The console gets one line per failure (a traceback each would bury the progress);
                # the traceback goes to errors.log, flushed now so a crash of this process keeps it.
                stamp = time.strftime("%Y-%m-%d %H:%M:%S")
                error_log.write(printable(f"=== {stamp} {episode_label(record)}: {record['error_type']} ===\n"))
                error_log.write(printable((details or record["error"]).rstrip("\n") + "\n\n"))
                error_log.flush()
                message = f"hifics-bench: episode failed: {episode_label(record)}: {record['error']}"
                bar.write(printable(message), file=sys.stderr)
        except OSError as error:
            raise OutputWriteError(out, error) from None
        if record["error_type"] != STOPPED_ERROR:
            streaks[agent] = streaks.get(agent, 0) + 1 if record["error"] is not None else 0
        if execution.max_errors and streaks.get(agent, 0) >= execution.max_errors and agent not in stopped:
            label = agent_label(*agent, config.grasp_planners)
            stopped[agent] = f"not run: {label} was stopped after {execution.max_errors} errors in a row (--max-errors)"
            bar.write(
                printable(
                    f"hifics-bench: stopping {label}: {execution.max_errors} episodes in a row failed; its other "
                    "episodes are recorded as 'stopped' (--max-errors N changes the limit, 0 never stops)"
                ),
                file=sys.stderr,
            )
        sa_total, ga_total = sa_total + record["sa"], ga_total + record["ga"]
        errors += record["error"] is not None
        count += 1
        bar.set_postfix_str(f"SA {sa_total / count:.1f}  GA {ga_total / count:.1f}  errors {errors}", refresh=False)
        bar.update()

    def skip_reason(episode: Episode) -> str | None:
        return stopped.get((episode.grounder, episode.planner))

    try:
        workers = _run(todo, config, execution, video_keys, check_keys, on_result, skip_reason)
    except BaseException:
        _close(results, error_log, out, quietly=True)
        raise
    finally:
        bar.close()
    _close(results, error_log, out)
    return {
        "backend": execution.backend,
        "workers": workers,
        "timeout_s": execution.timeout_s,
        "max_errors": execution.max_errors,
        "episodes_run": len(todo),
        "wall_s": time.perf_counter() - start,
    }


def _close(results, error_log, out: Path, quietly: bool = False) -> None:
    """Close the run's appended files; a failed final flush is an ``OutputWriteError`` unless ``quietly``
    (another error is already on its way out)."""
    for handle in (results, error_log):
        try:
            handle.close()
        except OSError as error:
            if not quietly:
                raise OutputWriteError(out, error) from None


def write_reports(out: Path, config: BenchConfig, execution: dict[str, Any]) -> dict[str, Any]:
    """summary.json, table.md, plots/ and report/index.html from results.jsonl; returns the summary."""
    records = sort_records(planned_records(read_results(out / RESULTS_FILE), config), config)
    summary = build_summary(records, config, collect_meta(config, execution))
    write_atomic(out / SUMMARY_FILE, json.dumps(summary, indent=2) + "\n")
    table = table_markdown(summary)
    write_atomic(out / TABLE_FILE, table)
    write_plots(summary, out / "plots")
    write_report(out, summary, records, table)
    return summary


def rebuild_reports(out: Path) -> dict[str, Any]:
    """summary.json, table.md, plots/ and the report of the run in ``out`` again, from its config.json and
    results.jsonl (and the execution facts its summary.json recorded, when it has one); returns the summary.

    Raises:
        BenchError: ``out`` holds no run, or a run is going on in it.
        OutputWriteError: a report could not be written.
    """
    out = Path(out)
    if not (out / CONFIG_FILE).is_file() or not (out / RESULTS_FILE).is_file():
        raise BenchError(
            f"{out} holds no benchmark run (no {CONFIG_FILE} and {RESULTS_FILE}): give a run's --out folder"
        )
    config = BenchConfig.from_json(json.loads((out / CONFIG_FILE).read_text()))
    execution: dict[str, Any] = {}
    if (out / SUMMARY_FILE).is_file():
        with contextlib.suppress(ValueError, KeyError, TypeError):
            execution = json.loads((out / SUMMARY_FILE).read_text())["meta"]["execution"]
    with run_lock(out):
        try:
            return write_reports(out, config, execution)
        except OSError as error:  # nothing to resume: the report is what failed
            raise OutputWriteError(out, error, again=f"run 'hifics-bench report {out}' again") from None


def episode_label(record: dict[str, Any]) -> str:
    """Which episode a record is, for people: grounder (+ planner), object split, level, category, index and seed."""
    conditions = record["conditions"]
    planner = record["planner"]
    return (
        f"{record['grounder']}{'' if planner == DEFAULT_PLANNER else ' + ' + planner} {record['split']} level "
        f"{record['level']} {record['category']} #{record['index']} seed {record['seed']}"
        + ("" if conditions == NOMINAL_LABEL else f" [{conditions}]")
        + (f" ({suffix})" if (suffix := episode_suffix(record)) else "")
    )


def _run(todo, config: BenchConfig, execution: Execution, video_keys, check_keys, on_result, skip_reason) -> int:
    """Execute ``todo`` on the chosen backend; returns the number of workers used."""
    if not todo:
        return 0
    runner_kwargs = {
        "views": config.views,
        "image_size": tuple(config.image_size),
        "object_packs": tuple(folder for folder, _ in config.object_packs),
        "grounder_args": config.grounder_args,
        "device": config.device,
        "position_frame": config.position_frame,
        "reuse_scenes": execution.reuse_scenes,
        "save_episodes": execution.save_episodes,
        "clips_of_failures_only": execution.video == VIDEO_FAILURES,
    }
    if execution.backend == "local":
        workers = execution.workers or min(2, os.cpu_count() or 1)
        threads = max(1, (os.cpu_count() or 1) // workers)
        with _grounder_servers(config, execution, threads) as served:
            supervise(
                todo,
                lambda: LocalWorker({**runner_kwargs, "threads": threads, "served": served}),
                workers,
                config.views,
                execution.timeout_s,
                on_result,
                video_keys,
                check_keys,
                skip_reason,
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
            lambda: RayWorker({**runner_kwargs, "threads": 1}),
            workers,
            config.views,
            execution.timeout_s,
            on_result,
            video_keys,
            check_keys,
            skip_reason,
        )
    finally:
        if started_here:
            ray.shutdown()
    return workers


def _grounder_servers(config: BenchConfig, execution: Execution, threads: int):
    """A server for each of the run's grounders when ``execution.grounder_server`` (or, left None, the device)
    says so; the grounder is then loaded there once, besides the check ``resolve_grounders`` made here."""
    on = execution.grounder_server if execution.grounder_server is not None else config.device == "cuda"
    names = config.grounders if on else ()
    return grounder_servers(
        names,
        {name: grounder_load_kwargs(name, config.grounder_args, config.device) for name in names},
        batch_size=execution.batch_size,
        max_wait_s=execution.max_wait_ms / 1000,
        # A worker's share of the cores, as its own copy would have had: torch's thread pool stalls at every
        # barrier while the workers' rendering holds a core it wants (measured on 2 shared cores, 2 workers:
        # one-view grounding 1.2 to 19 times slower with 2 threads than with 1, never faster).
        threads=threads,
        timeout_s=execution.timeout_s,
    )


def _require_ray():
    try:
        import ray
    except ImportError as error:
        raise BenchError("--backend ray needs Ray: pip install 'hifics-sim[ray]'") from error
    return ray
