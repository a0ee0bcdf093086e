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
from hifics_sim.bench.record import EpisodeRecord
from hifics_sim.bench.worker import STOPPED_ERROR, TIMEOUT_ERROR, WORKER_DIED_ERROR

# The files of a run's folder that its runs and resumes share.
CONFIG_FILE, RESULTS_FILE, EXECUTION_FILE, LOCK_FILE = "config.json", "results.jsonl", "execution.json", ".lock"
# Failures of the machinery, not scores of the grounder: ``resume`` runs these episodes again (the last:
# a grounder server that died under the episode, ``hifics_sim.bench.server``).
RERUN_ON_RESUME = (TIMEOUT_ERROR, WORKER_DIED_ERROR, STOPPED_ERROR, "GrounderServerError")


def read_results(path: Path, repair: bool = True) -> list[dict[str, Any]]:
    """The records in results.jsonl; a last line cut short by a kill (one that does not parse) is dropped.

    A last line that parses but lacks its newline (a file edited by hand, or joined from others) is a
    record like the others.

    Args:
        path: the results.jsonl file (absent: no records).
        repair: also make the file end on a line of its own, so that appending resumes there: cut the
            partial last line, or give a complete one its newline.

    Returns:
        One dict per line, in file order: each line read through ``EpisodeRecord`` (its fields checked,
        what a record of an earlier version lacks filled in), as ``EpisodeRecord.to_json`` gives it.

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
        try:
            records.append(EpisodeRecord.from_json(record).to_json())
        except ValueError as problem:
            raise BenchError(
                f"{path}: line {number} is not an episode record: {problem}; "
                "delete or fix that line (hifics-bench did not write it), then run again"
            ) from None
    return records


def _parses(line: bytes) -> bool:
    try:
        json.loads(line.decode("utf-8", "backslashreplace"))
    except json.JSONDecodeError:
        return False
    return True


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
