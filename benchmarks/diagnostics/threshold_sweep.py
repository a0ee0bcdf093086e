"""mIoU, P@50 and P@90 of a HiFi-CS grounder's one-region masks at several thresholds, on an export's split.

The probabilities are computed once per query and every threshold's mask is scored on them, so a sweep costs
one pass. Meant for choosing ``SIM_THRESHOLD`` on val, never on test:

    python -m benchmarks.diagnostics.threshold_sweep --data data/hifics_v5 --split val --level 3 --every 3
    python -m benchmarks.diagnostics.threshold_sweep --data data/hifics_v5 --arg checkpoint=run/hifics.safetensors
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from benchmarks.heldout import DEFAULT_GROUNDER
from grounding import load_grounder
from grounding.dataset import load_mask, load_rgb, read_split
from grounding.evaluate import add_grounder_args_option
from grounding.hifics import HiFiCSGrounder
from grounding.metrics import mask_iou
from grounding.regions import most_probable_region

BATCH = 8


def sweep(
    grounder: HiFiCSGrounder, data: Path, split: str, level: int | None, every: int, thresholds: list[float]
) -> dict:
    """Per threshold: mIoU, P@50, P@90 (percent) of the most probable region over the chosen records."""
    records = [r for r in read_split(data, split) if level is None or r.level == level][::every]
    if not records:
        raise ValueError(f"no records of level {level} in split {split!r} of {data}")
    ious: dict[float, list[float]] = {t: [] for t in thresholds}
    for start in tqdm(range(0, len(records), BATCH), desc="queries", unit="batch"):
        batch = records[start : start + BATCH]
        rgbs = [load_rgb(data / r.rgb_path) for r in batch]
        for record, probabilities in zip(
            batch, grounder.predict_proba_batch(rgbs, [r.text for r in batch]), strict=True
        ):
            target = load_mask(data / record.mask_path)
            for t in thresholds:
                ious[t].append(mask_iou(most_probable_region(probabilities, t), target))
    return {
        "queries": len(records),
        "by_threshold": {
            str(t): {
                "miou": 100 * float(np.mean(v)),
                "p50": 100 * float(np.mean(np.array(v) >= 0.5)),
                "p90": 100 * float(np.mean(np.array(v) >= 0.9)),
            }
            for t, v in ious.items()
        },
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", type=Path, required=True, help="exported dataset directory")
    parser.add_argument("--split", default="val", help="split to sweep on (default val)")
    parser.add_argument("--level", type=int, default=3, help="scene level; 0 = every level (default 3)")
    parser.add_argument("--every", type=int, default=1, help="take every N-th record (default 1)")
    parser.add_argument("--thresholds", type=float, nargs="+", default=[0.05, 0.1, 0.15, 0.2, 0.3, 0.4])
    parser.add_argument("--grounder", default=DEFAULT_GROUNDER, help="a HiFi-CS grounder name (default %(default)s)")
    add_grounder_args_option(parser)
    parser.add_argument("--out", type=Path, default=None, help="write the figures as JSON")
    args = parser.parse_args()
    if args.every < 1 or not all(0.0 <= t < 1.0 for t in args.thresholds):
        parser.error("--every must be >= 1 and every threshold in [0, 1)")
    grounder = load_grounder(args.grounder, **dict(args.grounder_args))
    if not isinstance(grounder, HiFiCSGrounder):
        parser.error(f"--grounder {args.grounder!r} is not a HiFi-CS grounder: it has no probabilities to sweep")
    start = time.perf_counter()
    figures = sweep(grounder, args.data, args.split, args.level or None, args.every, args.thresholds)
    figures.update(split=args.split, level=args.level, every=args.every, wall_s=time.perf_counter() - start)
    print(f"{figures['queries']} queries of {args.split} (level {args.level or 'all'}, every {args.every}):")
    for t, row in figures["by_threshold"].items():
        print(f"  threshold {t}: mIoU {row['miou']:.1f}  P@50 {row['p50']:.1f}  P@90 {row['p90']:.1f}")
    if args.out is not None:
        args.out.write_text(json.dumps(figures, indent=1))


if __name__ == "__main__":
    main()
