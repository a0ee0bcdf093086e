"""Median CPU time of a HiFi-CS grounder's ``predict`` on the env's 640x480 wrist images, and where it goes.

Resets ``HiFiCS-Grasp-v0`` on held-out level-3 scene seeds (``benchmarks.heldout``, as ``grounder_sa``), takes
each episode's first query, and times ``predict`` on every image, ``--repeats`` times over. After each
``predict`` it runs the same steps one by one, timing each: resize and normalise, image tower, text
tower, decoder, logits to probabilities at the image's size, and the mask (threshold, one region).
The medians of the steps add up to about the ``predict`` median; the rest is call overhead. Times are
wall-clock; the process CPU time per ``predict`` (all of torch's threads together) is printed beside them.

    python -m benchmarks.perf.predict_time
    python -m benchmarks.perf.predict_time --arg num_threads=1 --images 40
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from benchmarks.heldout import DEFAULT_GROUNDER, SEEDS_PER_LEVEL, held_out_seed
from grounding import load_grounder
from grounding.evaluate import add_grounder_args_option
from grounding.hifics import HiFiCSGrounder, probabilities_at_image_size
from hifics_sim.env import HiFiCSGraspEnv

LEVEL = 3


def held_out_images(count: int) -> list[tuple[np.ndarray, str]]:
    """(rgb, first query) of ``count`` held-out level-3 episodes."""
    env = HiFiCSGraspEnv(level=LEVEL)
    try:
        images = []
        for k in range(count):
            obs, _ = env.reset(seed=held_out_seed(LEVEL, k))
            images.append((obs["rgb"], obs["query"]))
        return images
    finally:
        env.close()


def time_steps(grounder: HiFiCSGrounder, rgb: np.ndarray, query: str) -> dict[str, float]:
    """Seconds per step of ``grounder.predict(rgb, query)``, each step run as ``predict`` runs it."""
    model = grounder.model
    times = {}

    def timed(name, step):
        start = time.perf_counter()
        result = step()
        times[name] = time.perf_counter() - start
        return result

    with torch.inference_mode():
        images = timed("resize + normalise", lambda: model.preprocess([rgb]))
        activations = timed("image tower", lambda: model.encode_image(images))
        # A text-token model's forward gets both from one pass; two calls here overstate its text tower.
        text = timed("text tower", lambda: model.encode_text([query]))
        states = model.encode_text_states([query]) if model.config.text_tokens else None
        logits = timed("decoder", lambda: model.decode(activations, text, images, states))
        probabilities = timed("to image size", lambda: probabilities_at_image_size(logits, [rgb.shape[:2]]))
    timed("mask", lambda: grounder.masks_from_probabilities(probabilities))
    return times


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument(
        "--grounder", default=DEFAULT_GROUNDER, help="a HiFi-CS grounder's registered name (default %(default)s)"
    )
    parser.add_argument("--images", type=int, default=20, help="held-out level-3 scenes (default 20)")
    parser.add_argument("--repeats", type=int, default=4, help="passes over the images (default 4)")
    add_grounder_args_option(parser)
    parser.add_argument("--out", type=Path, default=None, help="also write the figures as JSON")
    args = parser.parse_args()
    if not 1 <= args.images <= SEEDS_PER_LEVEL or args.repeats < 1:
        parser.error(f"--images must be in [1, {SEEDS_PER_LEVEL}] and --repeats at least 1")

    grounder = load_grounder(args.grounder, **dict(args.grounder_args))
    if not isinstance(grounder, HiFiCSGrounder):
        parser.error(f"{args.grounder} is a {type(grounder).__name__}; this script times HiFi-CS grounders")
    images = held_out_images(args.images)
    grounder.predict(*images[0])  # warm-up: the first call allocates
    predict, cpu, steps = [], [], {}
    for rgb, query in tqdm(images * args.repeats, unit="predict"):
        start, start_cpu = time.perf_counter(), time.process_time()
        grounder.predict(rgb, query)
        predict.append(time.perf_counter() - start)
        cpu.append(time.process_time() - start_cpu)
        for name, seconds in time_steps(grounder, rgb, query).items():
            steps.setdefault(name, []).append(seconds)

    step_ms = {name: 1000 * statistics.median(times) for name, times in steps.items()}
    figures = {
        "grounder": args.grounder,
        "torch_threads": torch.get_num_threads(),
        "calls": len(predict),
        "median_predict_ms": 1000 * statistics.median(predict),
        "p90_predict_ms": 1000 * float(np.percentile(predict, 90)),
        "median_predict_process_cpu_ms": 1000 * statistics.median(cpu),
        "median_step_ms": step_ms,
        "sum_of_step_medians_ms": sum(step_ms.values()),
    }
    print(f"{args.grounder}, {figures['calls']} calls, torch threads {figures['torch_threads']}")
    print(f"  predict: median {figures['median_predict_ms']:.1f} ms, p90 {figures['p90_predict_ms']:.1f} ms")
    print(
        f"  process CPU time per predict, all threads together: median {figures['median_predict_process_cpu_ms']:.1f} ms"
    )
    for name, ms in step_ms.items():
        print(f"  {name:<20} {ms:6.1f} ms")
    print(f"  {'sum of the steps':<20} {figures['sum_of_step_medians_ms']:6.1f} ms")
    if args.out:
        args.out.write_text(json.dumps(figures, indent=1))


if __name__ == "__main__":
    main()
