"""Evaluate any registered grounder on an exported split (``hifics-sim eval-grounder``).

The grounder sees each record's RGB image (and depth, when the record has one) at its stored
resolution and is scored against the stored mask there: IoU per sample, mIoU, P@50..P@90, IoU by
attribute count A and by attribute name (``grounding.metrics``). The split's other records on the same
image give that image's objects, so the report also says how often the prediction fell on the target
rather than on another object, and how well it outlined the target when it did. Records from the
simulator carry their scene level, and every figure is also given per level. Grounders that
declare ``uses_target_mask`` (the oracle: ``grounding.base.uses_ground_truth``) are handed the ground-truth mask.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from grounding.base import Grounder, uses_ground_truth
from grounding.dataset import GroundingRecord, load_depth, load_mask, load_rgb, read_split
from grounding.metrics import GroundingScores, mask_iou, picked_object, summarize
from grounding.registry import load_grounder


@dataclass(frozen=True)
class EvalReport:
    split: str
    scores: GroundingScores
    ious: list[float]  # per record, in split order
    picked: list[bool]  # per record: did the prediction fall on the target more than on any other object
    records: list[GroundingRecord]
    seconds_per_image: float  # wall time of the grounder's predict_batch calls per image
    by_level: dict[int, GroundingScores]  # the same figures over each scene level's records

    def to_json(self) -> dict:
        return {
            "split": self.split,
            "scores": self.scores.to_json(),
            "by_level": {str(level): scores.to_json() for level, scores in self.by_level.items()},
            "seconds_per_image": self.seconds_per_image,
            "samples": [
                {"text": r.text, "rgb_path": r.rgb_path, "iou": iou, "picked": picked}
                for r, iou, picked in zip(self.records, self.ious, self.picked, strict=True)
            ],
        }


def evaluate_grounder(
    grounder: Grounder,
    data_dir: str | Path,
    split: str,
    batch_size: int = 8,
    limit: int | None = None,
    progress: bool = True,
) -> EvalReport:
    """Score ``grounder`` on the first ``limit`` (default all) records of ``data_dir/<split>.json``."""
    if batch_size < 1:
        raise ValueError(f"batch_size must be >= 1, got {batch_size}")
    data_dir = Path(data_dir)
    records = read_split(data_dir, split)
    objects_of_image: dict[str, list[str]] = {}
    for record in records:
        objects = objects_of_image.setdefault(record.rgb_path, [])
        if record.mask_path not in objects:
            objects.append(record.mask_path)
    if limit is not None:
        if limit < 1:
            raise ValueError(f"limit must be >= 1, got {limit}")
        records = records[:limit]
    oracle = uses_ground_truth(grounder)
    ious: list[float] = []
    picked: list[bool] = []
    object_masks: dict[str, np.ndarray] = {}  # the current image's, by mask path
    predict_seconds = 0.0
    bar = tqdm(total=len(records), desc=f"evaluating on {split}", disable=not progress)
    for start in range(0, len(records), batch_size):
        chunk = records[start : start + batch_size]
        rgbs = [load_rgb(data_dir / r.rgb_path) for r in chunk]
        masks = [load_mask(data_dir / r.mask_path) for r in chunk]
        depths = [load_depth(data_dir / r.depth_path) if r.depth_path else None for r in chunk]
        extra = {"target_masks": masks} if oracle else {}
        began = time.perf_counter()
        predictions = grounder.predict_batch(rgbs, [r.text for r in chunk], depths, None, **extra)
        predict_seconds += time.perf_counter() - began
        for record, prediction, mask in zip(chunk, predictions, masks, strict=True):
            if prediction.shape != mask.shape:
                raise ValueError(
                    f"grounder returned a {prediction.shape} mask for the {mask.shape} image {record.rgb_path}"
                )
            ious.append(mask_iou(prediction, mask))
            objects = objects_of_image[record.rgb_path]
            if not set(objects) <= set(object_masks):
                object_masks = {path: load_mask(data_dir / path) for path in objects}
            choice = picked_object(prediction, [object_masks[path] for path in objects])
            picked.append(choice is not None and objects[choice] == record.mask_path)
        bar.update(len(chunk))
    bar.close()
    scores = _scores(records, ious, picked)
    by_level = {}
    for level in sorted({r.level for r in records if r.level is not None}):
        rows = [i for i, r in enumerate(records) if r.level == level]
        by_level[level] = _scores([records[i] for i in rows], [ious[i] for i in rows], [picked[i] for i in rows])
    return EvalReport(split, scores, ious, picked, records, predict_seconds / len(records), by_level)


def _scores(records: list[GroundingRecord], ious: list[float], picked: list[bool]) -> GroundingScores:
    return summarize(ious, [r.count for r in records], [r.attributes for r in records], picked=picked)


def write_report(report: EvalReport, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(report.to_json(), indent=1) + "\n")
    return path


def _grounder_arg(text: str) -> tuple[str, object]:
    """argparse type of ``--arg KEY=VALUE``: VALUE parsed as JSON when it can be, else kept as a string."""
    key, sep, value = text.partition("=")
    if not sep or not key:
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got {text!r}")
    try:
        return key, json.loads(value)
    except json.JSONDecodeError:
        return key, value  # a bare string such as a path


def add_grounder_args_option(parser: argparse.ArgumentParser) -> None:
    """``--arg KEY=VALUE`` (repeatable), collected as ``args.grounder_args`` for ``load_grounder(name, **dict(...))``."""
    parser.add_argument(
        "--arg",
        dest="grounder_args",
        action="append",
        type=_grounder_arg,
        default=[],
        metavar="KEY=VALUE",
        help="keyword argument for the grounder factory, repeatable (e.g. checkpoint=out/hifics.safetensors); "
        "VALUE is parsed as JSON when it can be",
    )


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``hifics-sim eval-grounder``."""
    parser.add_argument("--data", required=True, type=Path, help="exported dataset directory")
    parser.add_argument("--split", default="test", help="split to evaluate (default: test)")
    parser.add_argument(
        "--grounder", default="hifics", help="registered grounder name or plug-in 'package.module:ClassName'"
    )
    add_grounder_args_option(parser)
    parser.add_argument("--batch-size", type=int, default=8, help="images per predict_batch call")
    parser.add_argument("--limit", type=int, default=None, help="evaluate only the first N records")
    parser.add_argument("--out", type=Path, default=None, help="write the report (scores + per-sample IoU) as JSON")
    parser.add_argument("--no-progress", action="store_true", help="hide the progress bar")


def run(args: argparse.Namespace) -> int:
    """Run ``eval-grounder`` with parsed ``args``; returns the exit status."""
    grounder = load_grounder(args.grounder, **dict(args.grounder_args))
    report = evaluate_grounder(grounder, args.data, args.split, args.batch_size, args.limit, not args.no_progress)
    print(f"[{args.grounder} on {args.split}] {report.scores.format()}")
    for level, scores in report.by_level.items():
        print(f"[level {level}] {scores.format()}")
    print(f"{1000 * report.seconds_per_image:.1f} ms per image")
    if args.out is not None:
        print(f"report written to {write_report(report, args.out)}")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="eval-grounder", description=__doc__.split("\n\n")[0])
    add_arguments(parser)
    return run(parser.parse_args(argv))


if __name__ == "__main__":
    raise SystemExit(main())
