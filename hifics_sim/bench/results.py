"""A run's folder: made ready for a run (``prepare_output``), results.jsonl read back (each line checked, a line
cut by a kill repaired, one record per episode), the lock that keeps a second run out, atomic writes."""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
from pathlib import Path
from typing import Any

from hifics_sim.bench.errors import BenchError
from hifics_sim.bench.plan import BenchConfig, config_differences, plan_episodes, record_key
from hifics_sim.bench.worker import STOPPED_ERROR, TIMEOUT_ERROR, WORKER_DIED_ERROR

LOCK_FILE = ".lock"
CONFIG_FILE, RESULTS_FILE = "config.json", "results.jsonl"
# Failures of the machinery, not scores of the grounder: ``resume`` runs these episodes again (the last:
# a grounder server that died under the episode, ``hifics_sim.bench.server``).
RERUN_ON_RESUME = (TIMEOUT_ERROR, WORKER_DIED_ERROR, STOPPED_ERROR, "GrounderServerError")
# What each results.jsonl line must hold, and of which type, for the reports to be computed from it.
_RECORD_FIELDS: dict[str, tuple[type, ...]] = {
    "grounder": (str,),
    "split": (str,),
    "level": (int,),
    "category": (str,),
    "index": (int,),
    "seed": (int,),
    "sa": (int, float),
    "ga": (int, float),
    "error": (str, type(None)),
    "failure": (str, type(None)),
    "iou": (list,),
    "queries": (list,),
    "timings": (dict,),
}


def read_results(path: Path, repair: bool = True) -> list[dict[str, Any]]:
    """The records in results.jsonl; a last line cut short by a kill is dropped.

    Args:
        path: the results.jsonl file (absent: no records).
        repair: also cut that partial last line from the file, so that appending resumes on a line of its own.

    Returns:
        One dict per line, in file order.

    Raises:
        BenchError: a line is not JSON, or not an episode record (its number and what is wrong are named).
    """
    if not path.exists():
        return []
    data = path.read_bytes()
    complete = data[: data.rfind(b"\n") + 1]
    if repair and len(complete) != len(data):
        with path.open("r+b") as handle:
            handle.truncate(len(complete))
    records = []
    for number, line in enumerate(complete.decode("utf-8", "backslashreplace").splitlines(), start=1):
        try:
            record = json.loads(line)
        except json.JSONDecodeError as error:
            raise BenchError(f"{path}: line {number} is not valid JSON ({error}); the file is damaged") from error
        problem = _record_problem(record)
        if problem is not None:
            raise BenchError(
                f"{path}: line {number} is not an episode record: {problem}; "
                "delete or fix that line (hifics-bench did not write it), then run again"
            )
        records.append(record)
    return records


def _record_problem(record: Any) -> str | None:
    """What makes ``record`` unusable as a results.jsonl line, or None."""
    if not isinstance(record, dict):
        return f"it is a JSON {type(record).__name__}, not an object"
    missing = [key for key in _RECORD_FIELDS if key not in record]
    if missing:
        return f"it lacks the fields {missing}"
    for key, kinds in _RECORD_FIELDS.items():
        value = record[key]
        if not isinstance(value, kinds) or isinstance(value, bool):
            expected = " or ".join("null" if kind is type(None) else kind.__name__ for kind in kinds)
            return f"field {key!r} is {value!r}, not {expected}"
    return None


def planned_records(records: list[dict[str, Any]], config: BenchConfig) -> list[dict[str, Any]]:
    """The records of the config's episodes, one each: a hand-edited file may hold others, or repeats
    (the first one wins, unless it is a failure that ``RERUN_ON_RESUME`` names: a rerun replaces it)."""
    planned = {episode.key for episode in plan_episodes(config)}
    kept: dict[tuple, dict[str, Any]] = {}
    for record in records:
        key = record_key(record)
        if key in planned and (key not in kept or kept[key].get("error_type") in RERUN_ON_RESUME):
            kept[key] = record
    return list(kept.values())


def prepare_output(out: Path, config: BenchConfig, resume: bool) -> list[dict[str, Any]]:
    """Make ``out`` ready for ``config``; return the records already there (only with ``resume``). Without
    ``resume``, a folder with a run of ``config`` that has no episode yet is taken as a new one."""
    make_writable_folder(out)
    config_path = out / CONFIG_FILE
    if not config_path.exists():
        if any(path.name != LOCK_FILE for path in out.iterdir()):
            raise BenchError(f"output folder {str(out)!r} is not empty and holds no benchmark run; choose a new folder")
        config_path.write_text(json.dumps(config.to_json(), indent=2) + "\n")
        return []
    records = read_results(out / RESULTS_FILE, repair=resume)
    if not resume and records:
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
            f"{'--resume: ' if resume else ''}the run in {str(out)!r} has a different config "
            f"({'; '.join(differences)}){'' if resume else ' and no episode yet'}; repeat its settings or choose "
            "a new folder"
        )
    if not resume:
        # A run of this config that ended before its first episode (its grounder server did not start, say):
        # the same command starts it afresh.
        (out / RESULTS_FILE).unlink(missing_ok=True)
    return records


def make_writable_folder(out: Path) -> None:
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".write-test"
        probe.write_text("")
        probe.unlink()
    except OSError as error:
        raise BenchError(f"cannot write to the output folder {str(out)!r}: {error}") from error


@contextlib.contextmanager
def run_lock(out: Path):
    """Hold ``out/.lock`` (``flock``: released by the kernel if this process dies) for a whole run.

    Raises:
        BenchError: another run holds it.
    """
    with (out / LOCK_FILE).open("a+") as handle:
        try:
            fcntl.flock(handle.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            handle.seek(0)
            holder = handle.read().strip() or "another process"
            raise BenchError(
                f"another hifics-bench run ({holder}) is writing to {str(out)!r}; wait for it to end, "
                "or choose another folder"
            ) from None
        handle.truncate(0)
        handle.write(f"pid {os.getpid()}\n")
        handle.flush()
        try:
            yield
        finally:
            fcntl.flock(handle.fileno(), fcntl.LOCK_UN)


def write_atomic(path: Path, content: str | bytes) -> None:
    """Write ``content`` to ``path`` through a ``.partial`` file in the same folder renamed over it: a reader
    never sees half a file, and a write cut short (a full disk) leaves the old file or none, never a torn one."""
    partial = path.with_name(path.name + ".partial")
    try:
        if isinstance(content, bytes):
            partial.write_bytes(content)
        else:
            partial.write_text(content, errors="backslashreplace")
        partial.replace(path)
    finally:
        partial.unlink(missing_ok=True)
