"""Does a grounder tell "the smaller X" from "the larger X"? The check of tests/test_shipped_grounder.py, swept.

On held-out level-3 scenes (``grounder_sa.py``'s seeds) whose minimal query has a size word, the grounder is
asked for "Pick the smaller X." and "Pick the larger X." (X the target's name); a scene passes when the
right word's mask has IoU > 0.85 with the target and the other word's mask is non-empty and off the target.
Prints the passing seeds:

    python benchmarks/size_words.py --seeds 60
    python benchmarks/size_words.py --grounder hifics --arg checkpoint=run/hifics.safetensors
"""

from __future__ import annotations

import argparse
import json
import time

from grounder_sa import HELD_OUT_SEED_BASE  # the script beside this one
from tqdm import tqdm

from grounding import load_grounder
from grounding.evaluate import add_grounder_args_option
from grounding.metrics import mask_iou
from hifics_sim.env import HiFiCSGraspEnv

OPPOSITE = {"smaller": "larger", "larger": "smaller"}
HELD_OUT_FIRST_SEED = HELD_OUT_SEED_BASE + 1000 * 3  # grounder_sa.py's level-3 seeds: 3,503,000 on


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--grounder", default="hifics-sim", help="registered grounder name (default hifics-sim)")
    parser.add_argument("--seeds", type=int, default=60, help="scene seeds from 3,503,000 (default 60)")
    add_grounder_args_option(parser)
    args = parser.parse_args()
    grounder = load_grounder(args.grounder, **{"num_threads": 1, **dict(args.grounder_args)})
    env = HiFiCSGraspEnv(level=3)
    asked, passed = [], []
    start = time.perf_counter()
    try:
        for seed in tqdm(range(HELD_OUT_FIRST_SEED, HELD_OUT_FIRST_SEED + args.seeds), desc="scenes"):
            obs, info = env.reset(seed=seed)
            word = next((w for w in OPPOSITE if w in obs["query"].split()), None)
            if word is None:
                continue
            asked.append(seed)
            noun, target = info["target_name"], info["target_mask"]
            right = grounder.predict(obs["rgb"], f"Pick the {word} {noun}.")
            wrong = grounder.predict(obs["rgb"], f"Pick the {OPPOSITE[word]} {noun}.")
            if mask_iou(right, target) > 0.85 and wrong.any() and not (wrong & target).any():
                passed.append(seed)
    finally:
        env.close()
    figures = {
        "grounder": args.grounder,
        "scenes_with_a_size_word": len(asked),
        "passed": len(passed),
        "passing_seeds": passed,
        "wall_s": round(time.perf_counter() - start, 1),
    }
    print(json.dumps(figures, indent=1))


if __name__ == "__main__":
    main()
