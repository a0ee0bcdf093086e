"""Does a grounder tell "the smaller X" from "the larger X"? The check of tests/test_shipped_grounder.py, swept.

On held-out level-3 scenes (``benchmarks.heldout``'s seeds, as ``grounder_sa``) whose minimal query has a size
word, the grounder is asked for "Pick the smaller X." and "Pick the larger X." (X the target's name); a scene
passes when the right word's mask has IoU > 0.85 with the target and the other word's mask is non-empty and off
the target. Prints the passing seeds.

It also asks, in every view (``--views 5``: the five), the minimal query itself and the same query with its size
word swapped, and prints how often each mask is on the target (IoU >= 0.5, the env's rule) and how often the
right word's is while the other's is not: a decoder that ignores the word puts both on the same object.

    python -m benchmarks.diagnostics.size_words --seeds 60
    python -m benchmarks.diagnostics.size_words --seeds 100 --views 5 --arg checkpoint=run/hifics.safetensors
    python -m benchmarks.diagnostics.size_words --grounder hifics --arg checkpoint=run/hifics.safetensors
"""

from __future__ import annotations

import argparse
import json
import re
import time

from tqdm import tqdm

from benchmarks.heldout import DEFAULT_GROUNDER, SEEDS_PER_LEVEL, held_out_seed
from grounding import load_grounder
from grounding.evaluate import add_grounder_args_option
from grounding.metrics import mask_iou
from hifics_sim.env import HiFiCSGraspEnv

OPPOSITE = {"smaller": "larger", "larger": "smaller"}
LEVEL = 3


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--grounder", default=DEFAULT_GROUNDER, help="registered grounder name (default %(default)s)")
    parser.add_argument("--seeds", type=int, default=60, help="held-out level-3 scenes, the first ones (default 60)")
    parser.add_argument("--views", type=int, choices=(1, 5), default=1, help="wrist views per scene (default 1)")
    add_grounder_args_option(parser)
    args = parser.parse_args()
    if not 1 <= args.seeds <= SEEDS_PER_LEVEL:
        parser.error(f"--seeds must be in [1, {SEEDS_PER_LEVEL}]")
    grounder = load_grounder(args.grounder, **{"num_threads": 1, **dict(args.grounder_args)})
    env = HiFiCSGraspEnv(level=LEVEL, views=args.views)
    asked, passed = [], []
    swap = {"pairs": 0, "right_on_target": 0, "swapped_on_target": 0, "right_on_target_swapped_off": 0}
    start = time.perf_counter()
    try:
        for seed in tqdm([held_out_seed(LEVEL, k) for k in range(args.seeds)], desc="scenes"):
            obs, info = env.reset(seed=seed)
            word = next((w for w in OPPOSITE if w in obs["query"].split()), None)
            if word is None:
                continue
            asked.append(seed)
            rgbs = obs["rgb"] if args.views > 1 else obs["rgb"][None]
            targets = info["target_mask"] if args.views > 1 else info["target_mask"][None]
            noun = info["target_name"]
            right = grounder.predict(rgbs[0], f"Pick the {word} {noun}.")
            wrong = grounder.predict(rgbs[0], f"Pick the {OPPOSITE[word]} {noun}.")
            if mask_iou(right, targets[0]) > 0.85 and wrong.any() and not (wrong & targets[0]).any():
                passed.append(seed)
            swapped_query = re.sub(rf"\b{word}\b", OPPOSITE[word], obs["query"], count=1)
            for rgb, target in zip(rgbs, targets, strict=True):
                on_target = [
                    mask_iou(grounder.predict(rgb, query), target) >= env.iou_threshold
                    for query in (obs["query"], swapped_query)
                ]
                swap["pairs"] += 1
                swap["right_on_target"] += on_target[0]
                swap["swapped_on_target"] += on_target[1]
                swap["right_on_target_swapped_off"] += on_target[0] and not on_target[1]
    finally:
        env.close()
    figures = {
        "grounder": args.grounder,
        "scenes_with_a_size_word": len(asked),
        "passed": len(passed),
        "passing_seeds": passed,
        "views": args.views,
        "minimal_query_and_its_size_word_swapped": {
            "pairs": swap["pairs"],
            **{k: round(v / max(1, swap["pairs"]), 3) for k, v in swap.items() if k != "pairs"},
        },
        "wall_s": round(time.perf_counter() - start, 1),
    }
    print(json.dumps(figures, indent=1))


if __name__ == "__main__":
    main()
