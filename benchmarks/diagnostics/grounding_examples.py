"""Draw a grounder's masks on held-out exported queries: prediction in magenta, ground-truth outline in green.

    python -m benchmarks.diagnostics.grounding_examples --data data/hifics_v3 --out docs/grounding_level3.png

Takes every ``--every``-th query of ``--level`` in ``--split`` (default: 6 level-3 test queries, every
331st) and titles each panel with the query and its IoU.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

import hifics_sim  # noqa: F401  (sets MUJOCO_GL before anything imports mujoco)

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from benchmarks.heldout import DEFAULT_GROUNDER  # noqa: E402
from grounding.dataset import load_mask, load_rgb, read_split  # noqa: E402
from grounding.metrics import mask_iou  # noqa: E402
from grounding.registry import load_grounder  # noqa: E402


def outline(mask: np.ndarray) -> np.ndarray:
    """The mask's border pixels, two pixels wide."""
    inner = mask & np.roll(mask, 1, 0) & np.roll(mask, -1, 0) & np.roll(mask, 1, 1) & np.roll(mask, -1, 1)
    border = mask & ~inner
    return border | np.roll(border, 1, 0) | np.roll(border, 1, 1)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", type=Path, required=True, help="exported dataset directory")
    parser.add_argument("--split", default="test")
    parser.add_argument("--level", type=int, default=3, choices=(1, 2, 3))
    parser.add_argument("--grounder", default=DEFAULT_GROUNDER)
    parser.add_argument("--every", type=int, default=331, help="take every N-th query of the level")
    parser.add_argument("--panels", type=int, default=6)
    parser.add_argument("--out", type=Path, default=Path("grounding_examples.png"))
    args = parser.parse_args(argv)
    if args.every < 1 or args.panels < 1:
        parser.error("--every and --panels must be >= 1")
    records = [r for r in read_split(args.data, args.split) if r.level == args.level][:: args.every][: args.panels]
    if not records:
        parser.error(f"no level-{args.level} queries in {args.data}/{args.split}.json")
    grounder = load_grounder(args.grounder)
    columns = min(3, len(records))
    rows = -(-len(records) // columns)
    figure, axes = plt.subplots(rows, columns, figsize=(5 * columns, 4.4 * rows), squeeze=False)
    for ax in axes.flat:
        ax.axis("off")
    for ax, record in zip(axes.flat, records, strict=False):
        rgb, truth = load_rgb(args.data / record.rgb_path), load_mask(args.data / record.mask_path)
        prediction = grounder.predict(rgb, record.text)
        picture = rgb.astype(np.float64)
        picture[prediction] = 0.35 * picture[prediction] + 0.65 * np.array([255.0, 0.0, 255.0])
        picture[outline(truth)] = (0, 255, 0)
        ax.imshow(picture.astype(np.uint8))
        ax.set_title(f'"{record.text}"  IoU {mask_iou(prediction, truth):.2f}', fontsize=10)
    figure.suptitle(
        f"{args.grounder} on held-out level-{args.level} {args.split} scenes: "
        "prediction (magenta), ground-truth outline (green)"
    )
    figure.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(args.out, dpi=80)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
