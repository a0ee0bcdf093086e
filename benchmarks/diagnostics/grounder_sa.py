"""SA of a grounder on the env's query ladder, and its median ``predict`` time.

Runs the grounding phase of ``HiFiCS-Grasp-v0`` (the same code path the benchmark uses) on
held-out scene seeds (``benchmarks.heldout``: past the exported scenes, never used for training or tuning) and
prints the mean SA, the share of episodes grounded by the minimal query, and the median wall time on the CPU
per ``predict`` call.

    python -m benchmarks.diagnostics.grounder_sa --grounder hifics-sim --level 3 --episodes 100
    python -m benchmarks.diagnostics.grounder_sa --arg checkpoint=run/hifics.safetensors --arg threshold=0.3
    python -m benchmarks.diagnostics.grounder_sa --views 5 --objects novel-instance --episodes 100
    python -m benchmarks.diagnostics.grounder_sa --views 5 --episodes 100 --first-episode 500  # other scenes

With ``--views 5`` the grounder is asked once per view (top, front, back, left, right) with the
same query, and SA is the env's: the mean over views of each view's SA. "Grounded by the minimal
query" is then the share of (episode, view) pairs whose first mask was correct, and IoUs are
averaged over views and rounds. ``--objects`` picks the target's object split (the env's
``objects=``: seen scenes hold seen objects only; a novel split's target sits among distractors
of every split); figures are also broken down per view. ``minimal_query_outcomes`` says what the minimal
query's masks did: correct, partial (on the target, IoU too low), elsewhere (not one target pixel) or empty;
``minimal_query_by_relative_word`` gives its share correct when it has a size word (also "smaller" and "larger"
apart), a position word (and no size word) or neither: the relative words are where the minimal query fails.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from collections import Counter
from pathlib import Path

import numpy as np
from tqdm import tqdm

from assets import SPLITS
from benchmarks.heldout import DEFAULT_GROUNDER, SEEDS_PER_LEVEL, held_out_seed
from grounding import load_grounder
from grounding.evaluate import add_grounder_args_option
from grounding.metrics import mask_iou
from hifics_sim.env import NO_GRASP, HiFiCSGraspEnv, segmentation_accuracy
from hifics_sim.views import VIEW_NAMES

OUTCOMES = ("correct", "partial", "elsewhere", "empty")


def relative_word_kinds(attributes: dict[str, str]) -> list[str]:
    """Which relative word a query has: "size" (with or without a position word) and its value ("size: smaller"
    or "size: larger", so that a bias toward one shows), "position", or "neither"."""
    if "size" in attributes:
        return ["size", f"size: {attributes['size']}"]
    return ["position" if "position" in attributes else "neither"]


def minimal_query_outcome(mask: np.ndarray, target: np.ndarray, iou_threshold: float) -> str:
    """What the minimal query's mask did: correct (IoU >= ``iou_threshold``, the env's rule), partial (touches
    the target, IoU below it), elsewhere (not one target pixel) or empty (no pixel at all: the model found nothing)."""
    if mask_iou(mask, target) >= iou_threshold:  # first: an empty mask is correct where the target is hidden
        return "correct"
    if not mask.any():
        return "empty"
    return "partial" if (mask.astype(bool) & target.astype(bool)).any() else "elsewhere"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--grounder", default=DEFAULT_GROUNDER, help="registered grounder name (default %(default)s)")
    parser.add_argument("--level", type=int, default=3, choices=(1, 2, 3))
    parser.add_argument("--episodes", type=int, default=40)
    parser.add_argument(
        "--first-episode",
        type=int,
        default=0,
        help="index of the first held-out seed (default 0): a later start gives scenes that other comparisons "
        "have not looked at",
    )
    parser.add_argument("--views", type=int, default=1, choices=(1, 5), help="wrist-camera views per scene (default 1)")
    parser.add_argument("--objects", default="seen", choices=SPLITS, help="object split of the target (default seen)")
    add_grounder_args_option(parser)
    parser.add_argument(
        "--out", type=Path, default=None, help="write the figures, and each episode's queries and IoUs, as JSON"
    )
    args = parser.parse_args()
    if args.episodes < 1 or args.first_episode < 0 or args.first_episode + args.episodes > SEEDS_PER_LEVEL:
        parser.error(f"need --episodes >= 1, --first-episode >= 0 and their sum <= {SEEDS_PER_LEVEL}")

    grounder = load_grounder(args.grounder, **dict(args.grounder_args))
    env = HiFiCSGraspEnv(level=args.level, views=args.views, objects=args.objects)
    views = VIEW_NAMES[: args.views]
    sa, minimal, ious, predict_times, episodes = [], [], [], [], []
    outcomes: Counter[str] = Counter()
    by_relative_word: dict[str, list[bool]] = {}
    view_sa = {name: [] for name in views}
    view_minimal = {name: [] for name in views}
    start_time = time.perf_counter()
    with tqdm(range(args.first_episode, args.first_episode + args.episodes), unit="episode") as bar:
        for k in bar:
            seed = held_out_seed(args.level, k)
            obs, info = env.reset(seed=seed)
            target_masks = info["target_mask"] if args.views > 1 else info["target_mask"][None]
            first_round = True
            while obs["phase"] == 0:
                rgbs = obs["rgb"] if args.views > 1 else obs["rgb"][None]
                depths = obs["depth"] if args.views > 1 else obs["depth"][None]
                intrinsics = obs["intrinsics"] if args.views > 1 else obs["intrinsics"][None]
                poses = obs["camera_pose"] if args.views > 1 else obs["camera_pose"][None]
                masks = []
                for v in range(args.views):
                    camera = {"intrinsics": intrinsics[v], "pose": poses[v]}
                    start = time.perf_counter()
                    mask = grounder.predict(rgbs[v], obs["query"], depth=depths[v], camera=camera)
                    predict_times.append(time.perf_counter() - start)
                    masks.append(np.asarray(mask, np.uint8))
                if first_round:
                    outcomes.update(
                        minimal_query_outcome(m, t, env.iou_threshold) for m, t in zip(masks, target_masks, strict=True)
                    )
                    first_round = False
                action_mask = np.stack(masks) if args.views > 1 else masks[0]
                obs, _, _, _, info = env.step({"mask": action_mask, "grasp": NO_GRASP.copy()})
            rounds = info["correct_round"] if args.views > 1 else [info["correct_round"]]
            sa.append(info["sa"])
            for name, r in zip(views, rounds, strict=True):
                view_sa[name].append(segmentation_accuracy(r))
                view_minimal[name].append(r == 0)
            minimal.extend(r == 0 for r in rounds)
            for kind in relative_word_kinds(info["queries"][0]["attributes"]):
                by_relative_word.setdefault(kind, []).extend(r == 0 for r in rounds)
            ious.extend(np.ravel(info["iou"]).tolist())
            episodes.append(
                {
                    "seed": seed,
                    "target": info["target_name"],
                    "target_split": info["target_split"],
                    "sa": info["sa"],
                    "correct_round": info["correct_round"],
                    "queries": [q["text"] for q in info["queries"]],
                    "iou": info["iou"],
                }
            )
            bar.set_postfix(SA=f"{np.mean(sa):.1f}")
    env.close()
    figures = {
        "grounder": args.grounder,
        "grounder_args": dict(args.grounder_args),
        "level": args.level,
        "views": args.views,
        "objects": args.objects,
        "episodes": args.episodes,
        "first_episode": args.first_episode,
        "sa": float(np.mean(sa)),
        "grounded_by_minimal_query": float(np.mean(minimal)),
        "minimal_query_outcomes": {name: outcomes[name] / outcomes.total() for name in OUTCOMES},
        "minimal_query_by_relative_word": {
            kind: {"pairs": len(by_relative_word[kind]), "correct": round(float(np.mean(by_relative_word[kind])), 3)}
            for kind in ("size", "size: smaller", "size: larger", "position", "neither")
            if kind in by_relative_word
        },
        "miou_all_rounds": float(np.mean(ious)),
        "median_predict_ms_on_cpu": 1000 * statistics.median(predict_times),
        "wall_s": time.perf_counter() - start_time,
    }
    if args.views > 1:
        figures["per_view"] = {
            name: {"sa": float(np.mean(view_sa[name])), "grounded_by_minimal_query": float(np.mean(view_minimal[name]))}
            for name in views
        }
    print(json.dumps(figures, indent=1))
    if args.out:
        args.out.write_text(json.dumps({**figures, "per_episode": episodes}, indent=1))


if __name__ == "__main__":
    main()
