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
from assets.packs import load_pack
from grounding.metrics import DEFAULT_THRESHOLDS, mean_iou, precision_at
from hifics_sim.bench.language import (
    LANGUAGE_DEFINITIONS,
    is_absent,
    no_target_figures,
    phrasing_of,
    present_records,
)
from hifics_sim.bench.plan import (
    GA_HALF_WIDTH_TARGET,
    NOMINAL_LABEL,
    SA_HALF_WIDTH_TARGET,
    BenchConfig,
    record_agent,
    record_key,
)
from hifics_sim.bench.stats import (
    CONFIDENCE,
    bootstrap_mean_interval,
    bootstrap_ratio_interval,
    episodes_for_half_width,
    figure_seed,
    paired_bootstrap_interval,
    sign_flip_p_value,
    wilson_interval,
)
from hifics_sim.bench.worker import STOPPED_ERROR, TIMEOUT_ERROR, WORKER_DIED_ERROR

COMPARISONS = "comparisons"  # the one top-level key of a summary besides "meta" that is not a grounder
MAX_ATTRIBUTE_BIN = 4  # queries with 4 or more attributes share the paper's "A = 4" column

DEFINITIONS = {
    "units": "sa and ga in percent (0-100); miou and precision as fractions (0-1)",
    "sa": "segmentation accuracy: 100 for the minimal referring query, -25 per extra attribute, 0 if never "
    "grounded (mean over views with 5 views); mean over episodes",
    "ga": "grasping accuracy: 100 if the target is lifted and held, else 0; mean over episodes",
    "miou": "mean IoU over every query asked (each grounding round is one sample, and each view with 5 views)",
    "by_attribute_count": "mIoU of the asked queries grouped by their attribute count A (the noun counts as one); "
    f"A >= {MAX_ATTRIBUTE_BIN} is binned into '{MAX_ATTRIBUTE_BIN}'; miou_ci by the bootstrap over episodes, as miou's",
    "precision": "P@X: fraction of the asked queries' IoUs >= X/100",
    "overall": "mean over all episodes of the grounder (not a mean of cell means), every object split together",
    "agents": "results are keyed by grounder; with more than one grasp planner (--grasp-planner) by 'grounder + "
    "planner', each a grounder run with that planner on the same scenes (meta.config.grasp_planners lists them)",
    "by_split": "the same figures per object split (the target's): 'seen' scenes hold seen objects only (those "
    "training exports hold); 'novel-instance' targets are unseen variants of seen names, 'novel-class' targets "
    "have names no seen object has; novel targets stand among distractors of every split",
    "intervals": f"every sa, ga and miou has a {CONFIDENCE:.0%} interval beside it (sa_ci, ga_ci, miou_ci, same "
    "units): sa by the percentile bootstrap over the figure's episodes, miou by the same bootstrap resampling "
    "episodes and pooling the IoUs of those drawn, ga by the Wilson score interval of its success rate; each "
    "bootstrap is seeded from the figure's identity (grounder, split, group, metric), so the same records give "
    "the same interval in any order",
    "sample_size": "per grounder: the per-episode standard deviations of SA and GA (all its episodes) and the "
    "episodes per cell that would bring Ov-SA and Ov-GA to the half-width targets at that spread "
    "(normal approximation: n = (1.96 std / half-width)^2 over all cells of the run, per cell rounded up)",
    "by_conditions": "with more than one condition set (--conditions, --suite robustness): per set, the scores over "
    "its episodes and vs_nominal, its paired difference from nominal (the set minus nominal on the same scenes: "
    "paired bootstrap interval, sign-flip p-value); the other figures pool every set",
    "comparisons": "every pair of grounders (a, b) in config order, on the episodes both have (same object split, phrasing, "
    "level, category, seed and conditions; errored episodes count with their SA = GA = 0): diff = mean of "
    f"a - b (percentage points), ci its {CONFIDENCE:.0%} paired-bootstrap interval (episodes resampled as pairs), "
    "p the two-sided sign-flip permutation p-value of 'no difference'; overall and per object split",
    "errors": "episodes that crashed, timed out or were not run; scored SA = GA = 0, no IoU",
    "errors_by_type": "the errors by cause: the exception's class name (raised in the episode or loading its "
    f"grounder), '{TIMEOUT_ERROR}' (past the timeout or the worker setup allowance), '{WORKER_DIED_ERROR}' "
    f"(the worker process or Ray actor died), '{STOPPED_ERROR}' (not run: the grounder was stopped after "
    "--max-errors errors in a row), 'unknown' for records older than error_type; tracebacks are in errors.log",
    "failure_breakdown": "per grounder: one row per (object split, level, category) with a failed episode: its "
    "episodes, the count of each grasp failure reason ('error' for an episode that did not finish) and "
    "'grounding_missed', the episodes whose minimal query's mask was not right (SA < 100)",
    "deterministic": "per grounder: whether its first episode's first round, predicted twice on the same input, "
    "gave the same masks (false: its scores may not reproduce); null when that episode did not get that far",
    **LANGUAGE_DEFINITIONS,
}
VERSIONED_PACKAGES = ("hifics-sim", "mujoco", "mink", "gymnasium", "numpy", "torch", "open_clip_torch", "ray")


def sort_records(records: Iterable[dict[str, Any]], config: BenchConfig) -> list[dict[str, Any]]:
    """Records in the config's order: grounder, planner and condition set as listed, object split, then
    level, category (paper order), index."""
    grounder_rank = {name: i for i, name in enumerate(config.grounders)}
    planner_rank = {name: i for i, name in enumerate(config.grasp_planners)}
    conditions_rank = {label: i for i, label in enumerate(config.conditions)}

    def rank(record: dict[str, Any]) -> tuple:
        grounder, planner, conditions, split, level, category, index, phrasing, target = record_key(record)
        return (
            grounder_rank[grounder],
            planner_rank[planner],
            conditions_rank[conditions],
            SPLITS.index(split),
            level,
            CATEGORIES.index(category),
            index,
            phrasing,
            target,
        )

    return sorted(records, key=rank)


def iou_samples(record: dict[str, Any]) -> list[tuple[float, int]]:
    """(IoU, attribute count) of every query the episode asked, per view with 5 views."""
    samples = []
    for round_iou, query in zip(record["iou"], record["queries"], strict=True):
        for iou in round_iou if isinstance(round_iou, list) else [round_iou]:
            samples.append((float(iou), int(query["count"])))
    return samples


def scores(records: Sequence[dict[str, Any]], *identity: object) -> dict[str, Any]:
    """SA, GA (means, percent), mIoU (fraction; None without IoUs), each with its 95 % interval, and
    episode and error counts. ``identity`` names the figure (grounder, split, group): it seeds the bootstrap."""
    sa = np.array([r["sa"] for r in records], dtype=float)
    ga = np.array([r["ga"] for r in records], dtype=float)
    if not np.isin(ga, (0.0, 100.0)).all():
        raise ValueError(f"GA must be 0 or 100 per episode, got {sorted(set(ga.tolist()) - {0.0, 100.0})}")
    per_episode = [[iou for iou, _ in iou_samples(record)] for record in records]
    ious = [iou for episode in per_episode for iou in episode]
    successes = int(np.count_nonzero(ga))
    return {
        "sa": float(sa.mean()),
        "sa_ci": list(bootstrap_mean_interval(sa, figure_seed(*identity, "sa"))),
        "ga": float(ga.mean()),
        "ga_ci": [100 * bound for bound in wilson_interval(successes, len(ga))],
        "miou": mean_iou(ious) if ious else None,
        "miou_ci": list(
            bootstrap_ratio_interval(
                [sum(episode) for episode in per_episode],
                [len(episode) for episode in per_episode],
                figure_seed(*identity, "miou"),
            )
        )
        if ious
        else None,
        "episodes": len(records),
        "errors": sum(r["error"] is not None for r in records),
    }


def summarize_grounder(records: Sequence[dict[str, Any]], *identity: object) -> dict[str, Any]:
    """Every figure of one grounder's (sorted) records; ``identity`` (grounder, split) seeds their intervals."""
    levels = sorted({r["level"] for r in records})
    categories = [c for c in CATEGORIES if any(r["category"] == c for r in records)]
    per_episode = [iou_samples(record) for record in records]
    samples = [sample for episode in per_episode for sample in episode]
    by_count: dict[str, dict[str, Any]] = {}
    for bin_ in range(1, MAX_ATTRIBUTE_BIN + 1):
        binned = [[iou for iou, count in episode if min(count, MAX_ATTRIBUTE_BIN) == bin_] for episode in per_episode]
        group = [iou for episode in binned for iou in episode]
        if group:
            interval = bootstrap_ratio_interval(
                [sum(e) for e in binned], [len(e) for e in binned], figure_seed(*identity, "by_attribute_count", bin_)
            )
            by_count[str(bin_)] = {"miou": mean_iou(group), "miou_ci": list(interval), "n": len(group)}
    ious = [iou for iou, _ in samples]
    precision = precision_at(ious, DEFAULT_THRESHOLDS) if ious else {}
    timing_keys = sorted({key for r in records for key in r["timings"]})
    timed = [r for r in records if r["timings"]]
    # Records written before error_type existed (a run resumed across versions) count as "unknown".
    error_types = Counter(r["error_type"] or "unknown" for r in records if r["error"] is not None)
    return {
        "overall": scores(records, *identity, "overall"),
        "errors_by_type": dict(sorted(error_types.items())),
        "by_level": {
            str(level): scores([r for r in records if r["level"] == level], *identity, "by_level", level)
            for level in levels
        },
        "by_category": {
            c: scores([r for r in records if r["category"] == c], *identity, "by_category", c) for c in categories
        },
        "by_cell": {
            str(level): {
                c: scores(cell, *identity, "by_cell", level, c)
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
    """summary.json: ``meta``; one entry per agent of the config (a grounder, or with several grasp
    planners each grounder + planner) that has records: its figures over all of its episodes, the
    same figures per object split under ``by_split`` and the episodes per cell its spread asks for
    (``sample_size``); and ``comparisons``, every pair of those agents on the episodes both finished."""
    ordered = sort_records(records, config)
    summary: dict[str, Any] = {"meta": {**meta, "definitions": DEFINITIONS}}
    cells = len(config.objects) * len(config.levels) * len(config.categories)
    everything = {agent: [r for r in ordered if record_agent(r, config) == agent] for agent in config.agents}
    # SA and GA come from present targets only; absent ones are scored apart (``no_target``).
    mine = {grounder: present_records(part) for grounder, part in everything.items()}
    mine = {grounder: part for grounder, part in mine.items() if part}
    for grounder, part in mine.items():
        by_split = {split: [r for r in part if r["split"] == split] for split in config.objects}
        summary[grounder] = {
            **summarize_grounder(part, grounder),
            "by_split": {split: summarize_grounder(rows, grounder, split) for split, rows in by_split.items() if rows},
            "sample_size": sample_size(part, cells),
            "failure_breakdown": failure_breakdown(part),
        }
        checks = [r["deterministic"] for r in part if "deterministic" in r]
        summary[grounder]["deterministic"] = all(checks) if checks else None
        if len(config.conditions) > 1:
            summary[grounder]["by_conditions"] = conditions_figures(part, grounder, config.conditions)
        if len(config.phrasings) > 1:
            by_phrasing = {phrasing: [r for r in part if phrasing_of(r) == phrasing] for phrasing in config.phrasings}
            summary[grounder]["by_phrasing"] = {
                phrasing: summarize_grounder(rows, grounder, "phrasing", phrasing)
                for phrasing, rows in by_phrasing.items()
                if rows
            }
        if (no_target := no_target_figures(everything[grounder], config.phrasings)) is not None:
            summary[grounder]["no_target"] = no_target
    names = list(mine)
    summary[COMPARISONS] = [
        compare_records(mine[a], mine[b], a, b, config.objects) for i, a in enumerate(names) for b in names[i + 1 :]
    ]
    return summary


def failure_breakdown(records: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """Rows (split, level, category) of the (sorted) records that hold a failure: episodes, the count per
    failure reason and the episodes not grounded on the minimal query; in the records' order."""
    cells: dict[tuple[str, int, str], list[dict[str, Any]]] = {}
    for record in records:
        cells.setdefault((record["split"], record["level"], record["category"]), []).append(record)
    rows = []
    for (split, level, category), cell in cells.items():
        reasons = Counter(r["failure"] for r in cell if r["failure"] is not None)
        missed = sum(r["sa"] < 100 for r in cell)
        if reasons or missed:
            rows.append(
                {
                    "split": split,
                    "level": level,
                    "category": category,
                    "episodes": len(cell),
                    "reasons": dict(sorted(reasons.items())),
                    "grounding_missed": missed,
                }
            )
    return rows


def sample_size(records: Sequence[dict[str, Any]], cells: int) -> dict[str, Any]:
    """Per-episode standard deviations of SA and GA, and the episodes per cell (of ``cells``) that would
    bring Ov-SA and Ov-GA to the half-width targets at that spread; None with fewer than two episodes."""
    spreads = {
        metric: float(np.std([r[metric] for r in records], ddof=1)) if len(records) > 1 else None
        for metric in ("sa", "ga")
    }
    targets = {"sa": SA_HALF_WIDTH_TARGET, "ga": GA_HALF_WIDTH_TARGET}
    return {
        "sa_std": spreads["sa"],
        "ga_std": spreads["ga"],
        "half_width_targets": targets,
        "cells": cells,
        "episodes_per_cell": {
            metric: None if std is None else -(-episodes_for_half_width(std, targets[metric]) // cells)
            for metric, std in spreads.items()
        },
    }


def conditions_figures(records: Sequence[dict[str, Any]], grounder: str, labels: Sequence[str]) -> dict[str, Any]:
    """Per condition set: its scores, and (but for nominal) the paired difference from nominal on the
    same scenes (split, level, category, seed) and requests (phrasing): what the condition costs."""
    nominal = {pair_key(r)[:5]: r for r in records if conditions_label(r) == NOMINAL_LABEL}
    figures = {}
    for label in labels:
        rows = [r for r in records if conditions_label(r) == label]
        if not rows:
            continue
        figures[label] = {"overall": scores(rows, grounder, "conditions", label)}
        if label != NOMINAL_LABEL and nominal:
            pairs = [(r, nominal[key]) for r in rows if (key := pair_key(r)[:5]) in nominal]
            figures[label]["vs_nominal"] = paired_figures(pairs, grounder, label, "vs nominal")
    return figures


def conditions_label(record: dict[str, Any]) -> str:
    """The episode's conditions as a matching key (``EpisodeRecord.conditions``)."""
    return record["conditions"]


def pair_key(record: dict[str, Any]) -> tuple[str, int, str, int, str, str, bool]:
    """What makes two grounders' episodes the same: scene (split, level, category, seed), phrasing, conditions
    and whether the target is there (an absent-target episode shares its scene with a present-target one)."""
    return (
        record["split"], record["level"], record["category"], record["seed"], phrasing_of(record),
        conditions_label(record), is_absent(record),
    )  # fmt: skip


def compare_records(
    records_a: Sequence[dict[str, Any]],
    records_b: Sequence[dict[str, Any]],
    name_a: str,
    name_b: str,
    splits: Sequence[str],
) -> dict[str, Any]:
    """A minus B in SA and GA on the episodes both have, overall and per object split (those with pairs)."""
    by_key = {pair_key(r): r for r in records_b}
    pairs = [(a, by_key[key]) for a in records_a if (key := pair_key(a)) in by_key]
    by_split = {split: [pair for pair in pairs if pair[0]["split"] == split] for split in splits}
    return {
        "a": name_a,
        "b": name_b,
        "overall": paired_figures(pairs, name_a, name_b, "overall"),
        "by_split": {split: paired_figures(part, name_a, name_b, split) for split, part in by_split.items() if part},
    }


def paired_figures(pairs: Sequence[tuple[dict[str, Any], dict[str, Any]]], *identity: object) -> dict[str, Any]:
    """Per metric: the mean difference A - B, its paired-bootstrap 95 % interval and the sign-flip p-value."""
    figures: dict[str, Any] = {"episodes": len(pairs)}
    for metric in ("sa", "ga"):
        diffs = np.array([a[metric] - b[metric] for a, b in pairs], dtype=float)
        figures[metric] = (
            {
                "diff": float(diffs.mean()),
                "ci": list(paired_bootstrap_interval(diffs, figure_seed(*identity, metric))),
                "p": sign_flip_p_value(diffs, figure_seed(*identity, metric, "p")),
            }
            if len(diffs)
            else None
        )
    return figures


def grounder_sections(summary: dict[str, Any], split: str | None = None) -> dict[str, dict[str, Any]]:
    """The per-grounder part of a summary, in order; with ``split``, each grounder's figures on that object split."""
    sections = {name: section for name, section in summary.items() if name not in ("meta", COMPARISONS)}
    if split is None:
        return sections
    return {name: section["by_split"][split] for name, section in sections.items() if split in section["by_split"]}


def collect_meta(config: BenchConfig, execution: dict[str, Any]) -> dict[str, Any]:
    """Versions, git commit, config and machine of a run; ``execution`` says how it ran (workers, backend)."""
    return {
        "versions": {name: _version(name) for name in VERSIONED_PACKAGES},
        "git_commit": _git_commit(),
        "config": config.to_json(),
        # What a reader of the results must credit: each pack's licence and attribution.
        "object_packs": [load_pack(folder).describe() for folder, _ in config.object_packs],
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
