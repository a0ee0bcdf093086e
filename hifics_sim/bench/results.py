"""results.jsonl read back: each line checked, a line cut by a kill repaired, one record per episode; and the
lock that keeps a second run out of a run's folder."""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
from pathlib import Path
from typing import Any

from hifics_sim.bench.errors import BenchError
from hifics_sim.bench.plan import BenchConfig, plan_episodes, record_key
from hifics_sim.bench.worker import STOPPED_ERROR, TIMEOUT_ERROR, WORKER_DIED_ERROR

LOCK_FILE = ".lock"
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
