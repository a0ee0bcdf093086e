"""Grounding metrics as pure numpy functions: IoU, mIoU, P@X, and IoU grouped by attribute count and type.

Definitions (the paper's, Table 3):
- IoU of one prediction = |pred & gt| / |pred | gt|. When both masks are empty the prediction is
  exactly right and the IoU is 1.0; when only one is empty it is 0.0.
- mIoU = the mean of the per-sample IoUs.
- P@X = the fraction of samples with IoU >= X / 100 (X in 50, 60, 70, 80, 90 by default).
- IoU by count: mIoU over the samples whose query has A attributes (the object noun counts as one).
- IoU by attribute: mIoU over the samples whose query uses that attribute (``color``, ``position``, ...).

Where the other objects of each image are known (an export annotates every visible object), two more
figures separate choosing the object from outlining it:
- target picked = the fraction of predictions whose pixels fall more on the target than on any other
  object of the image (an empty prediction picks nothing);
- IoU when picked = the mIoU over those predictions.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass

import numpy as np

DEFAULT_THRESHOLDS: tuple[int, ...] = (50, 60, 70, 80, 90)


def mask_iou(pred: np.ndarray, gt: np.ndarray) -> float:
    """IoU of two masks of the same shape (bool, or 0/1 integers); 1.0 when both are empty."""
    pred, gt = np.asarray(pred), np.asarray(gt)
    if pred.shape != gt.shape:
        raise ValueError(f"pred and gt must have the same shape, got {pred.shape} and {gt.shape}")
    for name, mask in (("pred", pred), ("gt", gt)):
        if mask.dtype != np.bool_ and not np.isin(mask, (0, 1)).all():
            raise ValueError(f"{name} must be a bool mask or hold only 0 and 1")
    pred, gt = pred.astype(bool), gt.astype(bool)
    union = np.count_nonzero(pred | gt)
    if union == 0:
        return 1.0
    return float(np.count_nonzero(pred & gt) / union)


def _check_ious(ious: Iterable[float]) -> np.ndarray:
    array = np.asarray(list(ious), dtype=np.float64)
    if array.ndim != 1 or not np.all((array >= 0.0) & (array <= 1.0)):
        raise ValueError("ious must be a flat sequence of numbers in [0, 1]")
    return array


def mean_iou(ious: Iterable[float]) -> float:
    """mIoU; raises ValueError on an empty sequence (a mean of nothing is a bug, not 0)."""
    array = _check_ious(ious)
    if array.size == 0:
        raise ValueError("mean_iou needs at least one IoU")
    return float(array.mean())


def precision_at(ious: Iterable[float], thresholds: Sequence[int] = DEFAULT_THRESHOLDS) -> dict[int, float]:
    """P@X for each X in ``thresholds`` (percent): the fraction of IoUs >= X / 100."""
    array = _check_ious(ious)
    if array.size == 0:
        raise ValueError("precision_at needs at least one IoU")
    result = {}
    for threshold in thresholds:
        if not 0 <= threshold <= 100:
            raise ValueError(f"thresholds are percentages in [0, 100], got {threshold}")
        # The small tolerance keeps an IoU of exactly 0.5 from missing P@50 through float rounding.
        result[int(threshold)] = float(np.mean(array >= threshold / 100.0 - 1e-12))
    return result


def iou_by_count(ious: Iterable[float], counts: Sequence[int]) -> dict[int, float]:
    """mIoU per attribute count A, for every count that occurs (sorted)."""
    array = _check_ious(ious)
    counts = np.asarray(counts)
    if counts.shape != array.shape:
        raise ValueError(f"counts must have one entry per IoU ({array.size}), got {counts.shape}")
    return {int(c): float(array[counts == c].mean()) for c in np.unique(counts)}


def iou_by_attribute(ious: Iterable[float], attributes: Sequence[Iterable[str]]) -> dict[str, float]:
    """mIoU per attribute name, over the samples whose query uses it (sorted by name)."""
    array = _check_ious(ious)
    if len(attributes) != array.size:
        raise ValueError(f"attributes must have one entry per IoU ({array.size}), got {len(attributes)}")
    groups: dict[str, list[float]] = {}
    for iou, names in zip(array, attributes, strict=True):
        for name in names:
            groups.setdefault(name, []).append(float(iou))
    return {name: float(np.mean(groups[name])) for name in sorted(groups)}


def picked_object(pred: np.ndarray, object_masks: Sequence[np.ndarray]) -> int | None:
    """Index of the object mask the prediction covers most; None when it covers none of them."""
    pred = np.asarray(pred, dtype=bool)
    if not object_masks:
        raise ValueError("picked_object needs at least one object mask")
    overlaps = []
    for i, mask in enumerate(object_masks):
        if np.shape(mask) != pred.shape:
            raise ValueError(f"object_masks[{i}] has shape {np.shape(mask)}, the prediction {pred.shape}")
        overlaps.append(np.count_nonzero(pred & np.asarray(mask, dtype=bool)))
    best = int(np.argmax(overlaps))
    return best if overlaps[best] > 0 else None


@dataclass(frozen=True)
class GroundingScores:
    """The summary of a grounding evaluation (every IoU figure in [0, 1])."""

    n: int
    miou: float
    precision: dict[int, float]  # threshold percent -> fraction
    iou_by_count: dict[int, float]  # attribute count A -> mIoU (counts of 0, i.e. unknown, are left out)
    iou_by_attribute: dict[str, float]  # attribute name -> mIoU
    target_picked: float | None = None  # fraction of predictions on the target more than on any other object
    iou_when_picked: float | None = None  # mIoU of those predictions (None when there are none)

    def to_json(self) -> dict:
        # JSON object keys must be strings.
        data = asdict(self)
        data["precision"] = {str(k): v for k, v in self.precision.items()}
        data["iou_by_count"] = {str(k): v for k, v in self.iou_by_count.items()}
        return data

    def format(self) -> str:
        """A short human-readable table, in percent like the paper."""
        lines = [f"n = {self.n}   mIoU = {100 * self.miou:.2f}"]
        lines.append("  ".join(f"P@{k} = {100 * v:.2f}" for k, v in self.precision.items()))
        if self.iou_by_count:
            lines.append("IoU by A: " + "  ".join(f"A={k}: {100 * v:.2f}" for k, v in self.iou_by_count.items()))
        if self.iou_by_attribute:
            lines.append(
                "IoU by attribute: " + "  ".join(f"{k}: {100 * v:.2f}" for k, v in self.iou_by_attribute.items())
            )
        if self.target_picked is not None:
            when = "n/a" if self.iou_when_picked is None else f"{100 * self.iou_when_picked:.2f}"
            lines.append(f"target picked = {100 * self.target_picked:.2f} %   mIoU when picked = {when}")
        return "\n".join(lines)


def summarize(
    ious: Sequence[float],
    counts: Sequence[int] | None = None,
    attributes: Sequence[Mapping[str, str] | Iterable[str]] | None = None,
    thresholds: Sequence[int] = DEFAULT_THRESHOLDS,
    picked: Sequence[bool] | None = None,
) -> GroundingScores:
    """All the figures for one set of per-sample IoUs; counts of 0 mean "unknown" and are not grouped.

    ``picked``: per sample, whether the prediction picked the target (``picked_object``), if known.
    """
    array = _check_ious(ious)
    target_picked = iou_when_picked = None
    if picked is not None:
        picked_array = np.asarray(picked, dtype=bool)
        if picked_array.shape != array.shape:
            raise ValueError(f"picked must have one entry per IoU ({array.size}), got {picked_array.shape}")
        target_picked = float(picked_array.mean()) if array.size else None
        iou_when_picked = float(array[picked_array].mean()) if picked_array.any() else None
    by_count: dict[int, float] = {}
    if counts is not None:
        counts_array = np.asarray(counts)
        known = counts_array > 0
        by_count = iou_by_count(array[known], counts_array[known]) if known.any() else {}
    by_attribute = iou_by_attribute(array, [list(a) for a in attributes]) if attributes is not None else {}
    return GroundingScores(
        n=int(array.size),
        miou=mean_iou(array),
        precision=precision_at(array, thresholds),
        iou_by_count=by_count,
        iou_by_attribute=by_attribute,
        target_picked=target_picked,
        iou_when_picked=iou_when_picked,
    )
