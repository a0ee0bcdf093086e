"""A run's folder: made ready for a run (``prepare_output``), results.jsonl read back (each line checked, a line
cut by a kill repaired, one record per episode), the lock that keeps a second run out, atomic writes."""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

from hifics_sim.bench.errors import BenchError
from hifics_sim.bench.plan import BenchConfig, config_differences, plan_episodes, record_key
from hifics_sim.bench.worker import STOPPED_ERROR, TIMEOUT_ERROR, WORKER_DIED_ERROR

# The files of a run's folder that its runs and resumes share.
CONFIG_FILE, RESULTS_FILE, EXECUTION_FILE, LOCK_FILE = "config.json", "results.jsonl", "execution.json", ".lock"
# Failures of the machinery, not scores of the grounder: ``resume`` runs these episodes again (the last:
# a grounder server that died under the episode, ``hifics_sim.bench.server``).
RERUN_ON_RESUME = (TIMEOUT_ERROR, WORKER_DIED_ERROR, STOPPED_ERROR, "GrounderServerError")
_NUMBER = (int, float)


def _finite(value: Any, low: float, high: float) -> bool:
    return isinstance(value, _NUMBER) and not isinstance(value, bool) and low <= value <= high


def _integer(value: Any, low: int) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and value >= low


def _optional(check: Callable[[Any], bool]) -> Callable[[Any], bool]:
    return lambda value: value is None or check(value)


def _an_iou(value: Any) -> bool:
    # one view: a float per round; several views: a list of floats per round
    return _finite(value, 0.0, 1.0) or (isinstance(value, list) and all(_finite(v, 0.0, 1.0) for v in value))


def _a_query(value: Any) -> bool:
    return (
        isinstance(value, dict)
        and isinstance(value.get("text"), str)
        and _integer(value.get("count"), 0)
        and isinstance(value.get("attributes"), dict)
    )


def _text(value: Any) -> bool:
    return isinstance(value, str)


# What each results.jsonl line must hold, field by field, for the reports to be computed from it: the
# check and how a message states it. Fields a reader fills in for old records are checked when present.
_RECORD_FIELDS: dict[str, tuple[Callable[[Any], bool], str]] = {
    "grounder": (lambda v: _text(v) and v != "", "a non-empty string"),
    "split": (_text, "a string"),
    "level": (lambda v: _integer(v, 1), "an integer >= 1"),
    "category": (_text, "a string"),
    "index": (lambda v: _integer(v, 0), "an integer >= 0"),
    "seed": (lambda v: _integer(v, 0), "an integer >= 0"),
    "sa": (lambda v: _finite(v, 0.0, 100.0), "a number in [0, 100]"),
    "ga": (lambda v: _finite(v, 0.0, 100.0), "a number in [0, 100]"),
    "error": (_optional(_text), "a string or null"),
    "failure": (_optional(_text), "a string or null"),
    "iou": (lambda v: isinstance(v, list) and all(map(_an_iou, v)), "a list of IoUs in [0, 1] (a list per round)"),
    "queries": (
        lambda v: isinstance(v, list) and all(map(_a_query, v)),
        "a list of {text: string, count: integer >= 0, attributes: object}",
    ),
    "timings": (
        lambda v: isinstance(v, dict) and all(_finite(t, 0.0, float("inf")) for t in v.values()),
        "an object of durations in seconds (numbers >= 0)",
    ),
}
_OPTIONAL_FIELDS: dict[str, tuple[Callable[[Any], bool], str]] = {
    "planner": (_text, "a string"),
    "conditions": (lambda v: isinstance(v, str | dict), "a string"),
    "phrasing": (_text, "a string"),
    "views": (lambda v: _integer(v, 1), "an integer >= 1"),
    "target_present": (lambda v: isinstance(v, bool), "true or false"),
    "no_target_correct": (_optional(lambda v: isinstance(v, bool)), "true, false or null"),
    "false_grasp": (_optional(lambda v: isinstance(v, bool)), "true, false or null"),
    "deterministic": (lambda v: isinstance(v, bool), "true or false"),
    "error_type": (_optional(_text), "a string or null"),
    "correct_round": (_optional(lambda v: _integer(v, 0) or isinstance(v, list)), "an integer, a list or null"),
    "minimal_count": (_optional(lambda v: _integer(v, 0)), "an integer >= 0 or null"),
}


def read_results(path: Path, repair: bool = True) -> list[dict[str, Any]]:
    """The records in results.jsonl; a last line cut short by a kill (one that does not parse) is dropped.

    A last line that parses but lacks its newline (a file edited by hand, or joined from others) is a
    record like the others.

    Args:
        path: the results.jsonl file (absent: no records).
        repair: also make the file end on a line of its own, so that appending resumes there: cut the
            partial last line, or give a complete one its newline.

    Returns:
        One dict per line, in file order.

    Raises:
        BenchError: a line is not JSON, or not an episode record (its number and what is wrong are named).
    """
    if not path.exists():
        return []
    data = path.read_bytes()
    end = data.rfind(b"\n") + 1
    complete, last = data[:end], data[end:]
    if last.strip() and _parses(last):
        complete, last = complete + last + b"\n", b""
        if repair:
            with path.open("ab") as handle:
                handle.write(b"\n")
    elif repair and last:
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


def _parses(line: bytes) -> bool:
    try:
        json.loads(line.decode("utf-8", "backslashreplace"))
    except json.JSONDecodeError:
        return False
    return True


def _record_problem(record: Any) -> str | None:
    """What makes ``record`` unusable as a results.jsonl line (the first field found wrong), or None."""
    if not isinstance(record, dict):
        return f"it is a JSON {type(record).__name__}, not an object"
    missing = [key for key in _RECORD_FIELDS if key not in record]
    if missing:
        return f"it lacks the fields {missing}"
    checks = {**_RECORD_FIELDS, **{key: check for key, check in _OPTIONAL_FIELDS.items() if key in record}}
    for key, (check, expected) in checks.items():
        if not check(record[key]):
            return f"field {key!r} is {_shown(record[key])}, not {expected}"
    return None


def _shown(value: Any) -> str:
    text = json.dumps(value)
    return text if len(text) <= 80 else text[:77] + "..."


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
