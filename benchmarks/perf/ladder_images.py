"""A query ladder's rounds with the image tower run once per episode's views, against once per round, side by side.

``HiFiCSGrounder`` keeps the last call's image-tower activations and reuses them when the same images come
with new queries (the env's next, richer query on the same five views). This script plays held-out level-3,
5-view episodes' grounding phase with ``hifics-sim`` and grounds every round both ways, alternating which goes
first: ``predict_batch`` (the reuse) and the code before it (preprocess, image tower, text tower and decoder
on every call). The masks of the reuse drive the env. Prints the grounding time per episode and per round
after the first, and checks that both ways give the same masks in every round.

    python -m benchmarks.perf.ladder_images --scenes 8
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from collections.abc import Sequence

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # as hifics-bench workers run (bench/worker.py)

# ruff: noqa: E402  (the imports below must follow the environment settings)
import numpy as np
import torch

from benchmarks.heldout import DEFAULT_GROUNDER, held_out_seed
from grounding import load_grounder
from grounding.hifics import HiFiCSGrounder, probabilities_at_image_size
from hifics_sim.env import NO_GRASP, HiFiCSGraspEnv


def masks_before(grounder: HiFiCSGrounder, rgbs: Sequence[np.ndarray], queries: Sequence[str]) -> list[np.ndarray]:
    """``predict_batch`` as it was: the whole model on every call."""
    with torch.inference_mode():
        logits = grounder.model(grounder.model.preprocess(rgbs), queries)
        probabilities = probabilities_at_image_size(logits, [rgb.shape[:2] for rgb in rgbs])
    return grounder.masks_from_probabilities(probabilities)


def median(values: list[float]) -> float:
    return statistics.median(values) if values else float("nan")  # nan: every episode ended in its first round


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--grounder", default=DEFAULT_GROUNDER)
    parser.add_argument("--scenes", type=int, default=8)
    parser.add_argument("--threads", type=int, default=1, help="torch threads (a bench worker on 2 cores: 1)")
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    grounder = load_grounder(args.grounder)
    if not isinstance(grounder, HiFiCSGrounder):
        raise SystemExit(f"{args.grounder} is not a HiFiCSGrounder: no image tower to reuse")
    env = HiFiCSGraspEnv(level=3, views=5)
    # (way, round after the first?) -> seconds per call; per episode, the sum over its rounds
    calls: dict[tuple[str, bool], list[float]] = {(way, later): [] for way in ("before", "reuse") for later in (0, 1)}
    episodes: dict[str, list[float]] = {"before": [], "reuse": []}
    rounds, same = 0, True
    try:
        for k in range(args.scenes):
            obs, _ = env.reset(seed=held_out_seed(3, k))
            spent = {"before": 0.0, "reuse": 0.0}
            while obs["phase"] == 0:
                rgbs, queries = list(obs["rgb"]), [obs["query"]] * len(obs["rgb"])
                masks = {}
                for way in ("reuse", "before") if (k + obs["round"]) % 2 == 0 else ("before", "reuse"):
                    start = time.perf_counter()
                    masks[way] = (
                        grounder.predict_batch(rgbs, queries)
                        if way == "reuse"
                        else masks_before(grounder, rgbs, queries)
                    )
                    seconds = time.perf_counter() - start
                    calls[way, obs["round"] > 0].append(seconds)
                    spent[way] += seconds
                same &= all(np.array_equal(a, b) for a, b in zip(masks["reuse"], masks["before"], strict=True))
                rounds += 1
                action = {"mask": np.stack(masks["reuse"]).astype(np.uint8), "grasp": NO_GRASP.copy()}
                obs, *_ = env.step(action)
            for way, seconds in spent.items():
                episodes[way].append(seconds)
    finally:
        env.close()
    print(
        f"{args.grounder}, {args.scenes} level-3 episodes ({rounds} rounds) of 5 views at 640x480, {args.threads} thread(s), interleaved:"
    )
    for way, label in (("before", "whole model every round"), ("reuse", "image tower once per views")):
        print(
            f"  {label:<27}: {statistics.fmean(episodes[way]):.3f} s grounding per episode (mean); per round median "
            f"{median(calls[way, False]):.3f} s first, {median(calls[way, True]):.3f} s later"
        )
    print(
        f"  speedup (grounding per episode): {statistics.fmean(episodes['before']) / statistics.fmean(episodes['reuse']):.2f}x"
    )
    print(f"  same masks in every round: {same}")


if __name__ == "__main__":
    main()
