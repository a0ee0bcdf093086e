"""A round's five views grounded as five ``predict`` calls against one ``predict_batch`` call, side by side.

Resets ``HiFiCS-Grasp-v0`` with five views on held-out level-3 seeds, and for each scene's first query times
both ways of grounding its five 640x480 views, alternating which goes first; prints the medians per round and
checks that both give the same masks. This is the change ``RGSAgent`` made: one call per round.

    python -m benchmarks.perf.views_batch
    python -m benchmarks.perf.views_batch --grounder hifics-sim --scenes 8 --threads 1
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import torch

from benchmarks.heldout import DEFAULT_GROUNDER, held_out_seed
from grounding import load_grounder
from hifics_sim.env import HiFiCSGraspEnv


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--grounder", default=DEFAULT_GROUNDER)
    parser.add_argument("--scenes", type=int, default=8)
    parser.add_argument("--threads", type=int, default=1, help="torch threads (a bench worker on 2 cores: 1)")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    grounder = load_grounder(args.grounder)
    env = HiFiCSGraspEnv(level=3, views=5)
    single, batched = [], []
    try:
        for k in range(args.scenes):
            obs, _ = env.reset(seed=held_out_seed(3, k))
            rgbs, query = list(obs["rgb"]), obs["query"]
            grounder.predict_batch(rgbs[:1], [query])  # warm-up
            for order in (0, 1) if k % 2 == 0 else (1, 0):
                start = time.perf_counter()
                if order == 0:
                    one_by_one = [grounder.predict(rgb, query) for rgb in rgbs]
                    single.append(time.perf_counter() - start)
                else:
                    together = grounder.predict_batch(rgbs, [query] * len(rgbs))
                    batched.append(time.perf_counter() - start)
            if not all(np.array_equal(a, b) for a, b in zip(one_by_one, together, strict=True)):
                print(f"scene {k}: the batched masks differ from the single ones")
    finally:
        env.close()
    s, b = statistics.median(single), statistics.median(batched)
    print(f"{args.grounder}, {args.scenes} level-3 rounds of 5 views at 640x480, {args.threads} thread(s):")
    print(f"  5 x predict:       median {s:.3f} s per round")
    print(f"  1 x predict_batch: median {b:.3f} s per round  ({s / b:.2f}x faster)")


if __name__ == "__main__":
    main()
