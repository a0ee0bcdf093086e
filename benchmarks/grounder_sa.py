"""SA of a grounder on the env's query ladder, and its median ``predict`` time.

Runs the grounding phase of ``HiFiCS-Grasp-v0`` (the same code path the benchmark uses) on
held-out scene seeds — the export's test range, never used for training or validation — and
prints the mean SA, the share of episodes grounded by the minimal query, and the median wall time on the CPU
per ``predict`` call.

    python benchmarks/grounder_sa.py --grounder hifics-sim --level 3 --episodes 100
    python benchmarks/grounder_sa.py --arg checkpoint=run/hifics.safetensors --arg threshold=0.3
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from grounding import load_grounder
from grounding.evaluate import add_grounder_args_option
from hifics_sim.env import NO_GRASP, HiFiCSGraspEnv
from hifics_sim.export import SPLIT_SEED_BASE

# Past the exported test scenes (1000 per level at most), so these scenes were never exported.
HELD_OUT_SEED_BASE = SPLIT_SEED_BASE["test"] + 500_000


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--grounder", default="hifics-sim", help="registered grounder name (default hifics-sim)")
    parser.add_argument("--level", type=int, default=3, choices=(1, 2, 3))
    parser.add_argument("--episodes", type=int, default=40)
    add_grounder_args_option(parser)
    parser.add_argument(
        "--out", type=Path, default=None, help="write the figures, and each episode's queries and IoUs, as JSON"
    )
    args = parser.parse_args()

    grounder = load_grounder(args.grounder, **dict(args.grounder_args))
    env = HiFiCSGraspEnv(level=args.level)
    sa, minimal, ious, predict_times, episodes = [], [], [], [], []
    with tqdm(range(args.episodes), unit="episode") as bar:
        for k in bar:
            seed = HELD_OUT_SEED_BASE + 1000 * args.level + k
            obs, info = env.reset(seed=seed)
            while obs["phase"] == 0:
                camera = {"intrinsics": obs["intrinsics"], "pose": obs["camera_pose"]}
                start = time.perf_counter()
                mask = grounder.predict(obs["rgb"], obs["query"], depth=obs["depth"], camera=camera)
                predict_times.append(time.perf_counter() - start)
                obs, _, _, _, info = env.step({"mask": np.asarray(mask, np.uint8), "grasp": NO_GRASP.copy()})
            sa.append(info["sa"])
            minimal.append(info["correct_round"] == 0)
            ious.extend(info["iou"])
            episodes.append(
                {
                    "seed": seed,
                    "target": info["target_name"],
                    "sa": info["sa"],
                    "queries": [q["text"] for q in info["queries"]],
                    "iou": info["iou"],
                }
            )
            bar.set_postfix(SA=f"{np.mean(sa):.1f}")
    env.close()
    figures = {
        "grounder": args.grounder,
        "level": args.level,
        "episodes": args.episodes,
        "sa": float(np.mean(sa)),
        "grounded_by_minimal_query": float(np.mean(minimal)),
        "miou_all_rounds": float(np.mean(ious)),
        "median_predict_ms_on_cpu": 1000 * statistics.median(predict_times),
    }
    print(json.dumps(figures, indent=1))
    if args.out:
        args.out.write_text(json.dumps({**figures, "per_episode": episodes}, indent=1))


if __name__ == "__main__":
    main()
