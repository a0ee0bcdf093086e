"""The language axis in a run's records: which phrasing an episode's requests used, and the
absent-target episodes, scored apart from SA and GA.

An absent-target episode asks for an object that is not in the scene (``scenes.absent``); the
right answer is an empty mask. Its figures are the **no-target accuracy** (the share of such
episodes answered with an empty mask in every view) and the **false-grasp rate** (the share in
which a grasp was sent for the absent object). Records older than the language axis ran the seen
phrasing with the target present (``EpisodeRecord.from_json`` fills that in).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

from hifics_sim.bench.stats import wilson_interval

DEFAULT_PHRASING = "seen"
# summary.json's definitions of the figures this module adds.
LANGUAGE_DEFINITIONS = {
    "by_phrasing": "with more than one phrasing (--phrasing seen novel): the same figures per phrasing of the "
    "requests; 'seen' frames and synonyms are those training exports are written in, 'novel' ones occur in no "
    "exported training or validation query (scenes.language); the phrasings share scenes",
    "no_target": "with --absent-share > 0: the absent-target episodes (a request for an object that is not in the "
    "scene, on the same scenes), left out of every SA, GA and IoU figure: no_target_accuracy, the percentage "
    "answered with an empty mask (every view), and false_grasp_rate, the percentage in which a grasp was sent; "
    "Wilson 95 % intervals; errored episodes count as wrong; by_phrasing with more than one phrasing",
}


def phrasing_of(record: dict[str, Any]) -> str:
    return record["phrasing"]


def is_absent(record: dict[str, Any]) -> bool:
    return record["target_present"] is False


def present_records(records: Iterable[dict[str, Any]]) -> list[dict[str, Any]]:
    """The records SA and GA are computed from: those whose target was in the scene."""
    return [r for r in records if not is_absent(r)]


def no_target_figures(records: Sequence[dict[str, Any]], phrasings: Sequence[str]) -> dict[str, Any] | None:
    """No-target accuracy and false-grasp rate (percent, Wilson 95 % intervals) of the absent-target
    ``records`` among ``records`` (any others are ignored), overall and per phrasing; None without any.
    An episode that raised counts as answered wrongly, as it scores SA 0 on a present target."""
    absent = [r for r in records if is_absent(r)]
    if not absent:
        return None
    figures = _no_target_scores(absent)
    if len(phrasings) > 1:
        figures["by_phrasing"] = {
            phrasing: _no_target_scores(rows)
            for phrasing in phrasings
            if (rows := [r for r in absent if phrasing_of(r) == phrasing])
        }
    return figures


def _no_target_scores(records: Sequence[dict[str, Any]]) -> dict[str, Any]:
    n = len(records)
    correct = sum(r["no_target_correct"] is True for r in records)
    false_grasps = sum(r["false_grasp"] is True for r in records)
    return {
        "episodes": n,
        "errors": sum(r["error"] is not None for r in records),
        "no_target_accuracy": 100.0 * correct / n,
        "no_target_accuracy_ci": [100 * bound for bound in wilson_interval(correct, n)],
        "false_grasp_rate": 100.0 * false_grasps / n,
        "false_grasp_rate_ci": [100 * bound for bound in wilson_interval(false_grasps, n)],
    }


def episode_suffix(record: dict[str, Any]) -> str:
    """What tells a record's episode from the seen-phrasing, present-target one on its scene, for
    labels and file names ("" for that one)."""
    parts = [phrasing_of(record)] if phrasing_of(record) != DEFAULT_PHRASING else []
    return "_".join(parts + (["absent"] if is_absent(record) else []))
