"""results.jsonl -> summary.json: pure aggregation, sorted so that the same records give the same summary.

A resumed run's records arrive in a different order from a clean run's; they are sorted by episode
before any sum, so the float results agree to the last bit (only ``timings`` differ).
"""

from __future__ import annotations

import importlib.metadata
import os
import platform
import subprocess
from collections import Counter
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from assets import CATEGORIES, SPLITS
from grounding.metrics import DEFAULT_THRESHOLDS, mean_iou, precision_at
from hifics_sim.bench.plan import BenchConfig, record_key
from hifics_sim.bench.worker import TIMEOUT_ERROR, WORKER_DIED_ERROR

MAX_ATTRIBUTE_BIN = 4  # queries with 4 or more attributes share the paper's "A = 4" column

DEFINITIONS = {
    "units": "sa and ga in percent (0-100); miou and precision as fractions (0-1)",
    "sa": "segmentation accuracy: 100 for the minimal referring query, -25 per extra attribute, 0 if never "
    "grounded (mean over views with 5 views); mean over episodes",
    "ga": "grasping accuracy: 100 if the target is lifted and held, else 0; mean over episodes",
    "miou": "mean IoU over every query asked (each grounding round is one sample, and each view with 5 views)",
    "by_attribute_count": "mIoU of the asked queries grouped by their attribute count A (the noun counts as one); "
    f"A >= {MAX_ATTRIBUTE_BIN} is binned into '{MAX_ATTRIBUTE_BIN}'",
    "precision": "P@X: fraction of the asked queries' IoUs >= X/100",
    "overall": "mean over all episodes of the grounder (not a mean of cell means), every object split together",
    "by_split": "the same figures per object split (the target's): 'seen' scenes hold seen objects only (those "
    "training exports hold); 'novel-instance' targets are unseen variants of seen names, 'novel-class' targets "
    "have names no seen object has; novel targets stand among distractors of every split",
    "errors": "episodes that crashed or timed out; scored SA = GA = 0, no IoU",
    "errors_by_type": "the errors by cause: the exception's class name (raised in the episode or loading its "
    f"grounder), '{TIMEOUT_ERROR}' (past the timeout or the worker setup allowance) or '{WORKER_DIED_ERROR}' "
    "(the worker process or Ray actor died), 'unknown' for records older than error_type; tracebacks are in errors.log",
}
VERSIONED_PACKAGES = ("hifics-sim", "mujoco", "mink", "gymnasium", "numpy", "torch", "open_clip_torch", "ray")


def sort_records(records: Iterable[dict[str, Any]], config: BenchConfig) -> list[dict[str, Any]]:
    """Records in the config's order: grounder as listed, object split, then level, category (paper order), index."""
    grounder_rank = {name: i for i, name in enumerate(config.grounders)}

    def rank(record: dict[str, Any]) -> tuple:
        grounder, split, level, category, index = record_key(record)
        return (grounder_rank[grounder], SPLITS.index(split), level, CATEGORIES.index(category), index)

    return sorted(records, key=rank)


def iou_samples(record: dict[str, Any]) -> list[tuple[float, int]]:
    """(IoU, attribute count) of every query the episode asked, per view with 5 views."""
    samples = []
    for round_iou, query in zip(record["iou"], record["queries"], strict=True):
        for iou in round_iou if isinstance(round_iou, list) else [round_iou]:
            samples.append((float(iou), int(query["count"])))
    return samples


def scores(records: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """SA, GA (means, percent), mIoU (fraction; None without IoUs), episode and error counts."""
    ious = [iou for record in records for iou, _ in iou_samples(record)]
    return {
        "sa": float(np.mean([r["sa"] for r in records])),
        "ga": float(np.mean([r["ga"] for r in records])),
        "miou": mean_iou(ious) if ious else None,
        "episodes": len(records),
        "errors": sum(r["error"] is not None for r in records),
    }


def summarize_grounder(records: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Every figure of one grounder's (sorted) records."""
    levels = sorted({r["level"] for r in records})
    categories = [c for c in CATEGORIES if any(r["category"] == c for r in records)]
    samples = [sample for record in records for sample in iou_samples(record)]
    by_count: dict[str, dict[str, Any]] = {}
    for bin_ in range(1, MAX_ATTRIBUTE_BIN + 1):
        group = [iou for iou, count in samples if min(count, MAX_ATTRIBUTE_BIN) == bin_]
        if group:
            by_count[str(bin_)] = {"miou": mean_iou(group), "n": len(group)}
    ious = [iou for iou, _ in samples]
    precision = precision_at(ious, DEFAULT_THRESHOLDS) if ious else {}
    timing_keys = sorted({key for r in records for key in r["timings"]})
    timed = [r for r in records if r["timings"]]
    # Records written before error_type existed (a run resumed across versions) count as "unknown".
    error_types = Counter(r.get("error_type", "unknown") for r in records if r["error"] is not None)
    return {
        "overall": scores(records),
        "errors_by_type": dict(sorted(error_types.items())),
        "by_level": {str(level): scores([r for r in records if r["level"] == level]) for level in levels},
        "by_category": {c: scores([r for r in records if r["category"] == c]) for c in categories},
        "by_cell": {
            str(level): {
                c: scores(cell)
                for c in categories
                if (cell := [r for r in records if r["level"] == level and r["category"] == c])
            }
            for level in levels
        },
        "by_attribute_count": by_count,
        "precision": {f"P@{threshold}": value for threshold, value in precision.items()},
        "failures": dict(sorted(Counter(r["failure"] or "none" for r in records).items())),
        "timings": {key: float(np.mean([r["timings"][key] for r in timed])) for key in timing_keys},
    }


def build_summary(records: Iterable[dict[str, Any]], config: BenchConfig, meta: dict[str, Any]) -> dict[str, Any]:
    """summary.json: ``meta`` plus one entry per grounder of the config that has records: its figures
    over all of its episodes, and the same figures per object split under ``by_split``."""
    ordered = sort_records(records, config)
    summary: dict[str, Any] = {"meta": {**meta, "definitions": DEFINITIONS}}
    for grounder in config.grounders:
        mine = [r for r in ordered if r["grounder"] == grounder]
        if mine:
            by_split = {split: [r for r in mine if r["split"] == split] for split in config.objects}
            summary[grounder] = {
                **summarize_grounder(mine),
                "by_split": {split: summarize_grounder(part) for split, part in by_split.items() if part},
            }
    return summary


def grounder_sections(summary: dict[str, Any], split: str | None = None) -> dict[str, dict[str, Any]]:
    """The per-grounder part of a summary, in order; with ``split``, each grounder's figures on that object split."""
    sections = {name: section for name, section in summary.items() if name != "meta"}
    if split is None:
        return sections
    return {name: section["by_split"][split] for name, section in sections.items() if split in section["by_split"]}


def collect_meta(config: BenchConfig, execution: dict[str, Any]) -> dict[str, Any]:
    """Versions, git commit, config and machine of a run; ``execution`` says how it ran (workers, backend)."""
    return {
        "versions": {name: _version(name) for name in VERSIONED_PACKAGES},
        "git_commit": _git_commit(),
        "config": config.to_json(),
        "machine": {
            "platform": platform.platform(),
            "python": platform.python_version(),
            "processor": platform.processor() or platform.machine(),
            "cpu_count": os.cpu_count(),
        },
        "execution": execution,
    }


def _version(package: str) -> str | None:
    try:
        return importlib.metadata.version(package)
    except importlib.metadata.PackageNotFoundError:
        return None


def _git_commit() -> str | None:
    """HEAD of the checkout this package runs from, with '+dirty' for uncommitted changes; None outside git."""
    root = Path(__file__).resolve().parents[2]
    try:
        head = subprocess.run(
            ["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True, check=True, timeout=10
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            check=True,
            timeout=10,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return head + ("+dirty" if dirty else "")
