"""How far apart does a HiFi-CS model's text tower put two queries that differ in one word?

The decoder reads a query only through the text tower's pooled embedding (FiLM), so two queries whose
embeddings nearly coincide ("the smaller X" / "the larger X") get nearly the same mask, whatever the
decoder learned. Prints, for pairs that differ in a relative word, a colour, a name or a synonym, the cosine
of their embeddings and their distance over the mean embedding norm:

    python -m benchmarks.diagnostics.text_pairs
    python -m benchmarks.diagnostics.text_pairs --checkpoint runs/decoder_v5_text/hifics.safetensors
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch

from grounding.hifics import DEFAULT_CHECKPOINT, HiFiCS

PAIRS: tuple[tuple[str, str, str], ...] = (
    ("size", "Pick the smaller red apple.", "Pick the larger red apple."),
    ("size", "Grab the smaller white charger adapter.", "Grab the larger white charger adapter."),
    ("size", "I need the smaller pump bottle.", "I need the larger pump bottle."),
    ("size", "I need the larger pump bottle.", "I need the pump bottle."),
    ("position", "Grab the apple on the left.", "Grab the apple on the right."),
    ("position", "Fetch the coke can in the front.", "Fetch the coke can in the back."),
    ("colour", "Pick the red apple.", "Pick the green apple."),
    ("name", "Pick the red apple.", "Pick the banana."),
    ("synonym", "Grab the coke can.", "Grab the coca cola."),
    ("synonym", "Grab the tape roll.", "Grab the duct tape."),
)


def pair_distances(model: HiFiCS, pairs=PAIRS) -> list[dict]:
    """Each pair's cosine and distance (relative to the mean norm of the two embeddings)."""
    rows = []
    with torch.inference_mode():
        for kind, first, second in pairs:
            a, b = model.encode_text([first, second]).float()
            scale = 0.5 * (a.norm() + b.norm())
            rows.append(
                {
                    "kind": kind,
                    "pair": [first, second],
                    "cosine": round(float(torch.nn.functional.cosine_similarity(a, b, dim=0)), 3),
                    "relative_distance": round(float((a - b).norm() / scale), 3),
                }
            )
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--checkpoint", type=Path, default=DEFAULT_CHECKPOINT, help="a HiFiCS model file")
    parser.add_argument("--out", type=Path, default=None, help="also write the rows as JSON here")
    args = parser.parse_args()
    rows = pair_distances(HiFiCS.load(args.checkpoint).eval())
    print(f"{args.checkpoint}")
    print(f"{'kind':<9} {'cosine':>7} {'rel. dist':>9}  pair")
    for row in rows:
        print(f"{row['kind']:<9} {row['cosine']:>7.3f} {row['relative_distance']:>9.3f}  {' / '.join(row['pair'])}")
    if args.out:
        args.out.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
