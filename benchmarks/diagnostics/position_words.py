"""SA on queries with a position word, per view, with position words in the robot's or each camera's frame.

Runs the grounding phase of ``HiFiCS-Grasp-v0`` with five views (the paper's; the agent's ``predict_batch``
path, as ``hifics-bench`` runs it) on held-out scenes (``benchmarks.heldout``), once with
``position_frame="robot"`` (every view is asked the same query, its left the robot's) and once with
``"camera"`` (each view is asked its own query, its left the image's), on the same scenes. Per frame and
view it prints:

- ``minimal_has_position``: SA over the episodes whose (view's) minimal query holds a position word, and
  their number: where the word alone decides;
- ``ladder_has_position``: SA over the episodes whose ladder says a position at some step;
- ``position_query_correct``: the share of asked queries holding a position word whose mask was right
  (asked only after the shorter queries failed, so the hard cases);
- ``every_position_query_correct``: every query of the view's ladder that holds a position word, each asked of
  that view directly (``predict``, the same grounder): the share whose mask was right.

    python -m benchmarks.diagnostics.position_words                         # hifics-sim, levels 2 3, 20 each
    python -m benchmarks.diagnostics.position_words --grounder oracle --episodes 5
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
from tqdm import tqdm

from benchmarks.heldout import DEFAULT_GROUNDER, SEEDS_PER_LEVEL, held_out_seed
from grounding import load_grounder, uses_ground_truth
from grounding.evaluate import add_grounder_args_option
from grounding.metrics import mask_iou
from hifics_sim.agent import RGSAgent
from hifics_sim.env import HiFiCSGraspEnv, segmentation_accuracy
from hifics_sim.views import VIEW_NAMES
from scenes.attributes import POSITION_FRAMES


def _figures(values: list[float]) -> dict:
    return {"episodes": len(values), "sa": round(float(np.mean(values)), 1) if values else None}


def _share(outcomes: list[bool]) -> dict:
    return {"queries": len(outcomes), "share": round(float(np.mean(outcomes)), 3) if outcomes else None}


def _correct(grounder, obs: dict, info: dict, view: int, query: str, iou_threshold: float) -> bool:
    camera = {"intrinsics": obs["intrinsics"][view], "pose": obs["camera_pose"][view]}
    extra = {"target_mask": info["target_mask"][view]} if uses_ground_truth(grounder) else {}
    mask = grounder.predict(obs["rgb"][view], query, depth=obs["depth"][view], camera=camera, **extra)
    return mask_iou(np.asarray(mask, bool), info["target_mask"][view]) >= iou_threshold


def run_frame(grounder, frame: str, levels: list[int], episodes: int, image_size: tuple[int, int]) -> dict:
    env = HiFiCSGraspEnv(level=levels[0], views=5, image_size=image_size, position_frame=frame)
    agent = RGSAgent(grounder)
    minimal = {name: [] for name in VIEW_NAMES}
    anywhere = {name: [] for name in VIEW_NAMES}
    correct = {name: [] for name in VIEW_NAMES}
    direct = {name: [] for name in VIEW_NAMES}
    for level in levels:
        for k in tqdm(range(episodes), desc=f"{frame} L{level}", unit="episode"):
            obs, info = env.reset(seed=held_out_seed(level, k), options={"level": level})
            ladders = info.get("view_ladders") or [info["ladder"]] * len(VIEW_NAMES)
            for view, name in enumerate(VIEW_NAMES):
                direct[name] += [
                    _correct(grounder, obs, info, view, query["text"], env.iou_threshold)
                    for query in ladders[view]
                    if "position" in query["attributes"]
                ]
            while obs["phase"] == 0:
                obs, _, _, _, info = env.step(agent.act(obs, info))
            for view, name in enumerate(VIEW_NAMES):
                ladder = ladders[view]
                sa = segmentation_accuracy(info["correct_round"][view])
                if "position" in ladder[0]["attributes"]:
                    minimal[name].append(sa)
                if any("position" in query["attributes"] for query in ladder):
                    anywhere[name].append(sa)
                for round_index, ious in enumerate(info["iou"]):
                    if round_index < len(ladder) and "position" in ladder[round_index]["attributes"]:
                        correct[name].append(ious[view] >= env.iou_threshold)
    env.close()
    return {
        name: {
            "minimal_has_position": _figures(minimal[name]),
            "ladder_has_position": _figures(anywhere[name]),
            "position_query_correct": _share(correct[name]),
            "every_position_query_correct": _share(direct[name]),
        }
        for name in VIEW_NAMES
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--grounder", default=DEFAULT_GROUNDER, help="registered grounder name (default %(default)s)")
    parser.add_argument("--levels", type=int, nargs="+", default=[2, 3], choices=(2, 3))
    parser.add_argument("--episodes", type=int, default=20, help="held-out scenes per level (default 20)")
    parser.add_argument("--image-size", type=int, nargs=2, default=[640, 480], metavar=("W", "H"))
    add_grounder_args_option(parser)
    args = parser.parse_args()
    if not 1 <= args.episodes <= SEEDS_PER_LEVEL:
        parser.error(f"need 1 <= --episodes <= {SEEDS_PER_LEVEL}")
    grounder = load_grounder(args.grounder, **dict(args.grounder_args))
    start = time.perf_counter()
    figures = {
        "grounder": args.grounder,
        "levels": args.levels,
        "episodes_per_level": args.episodes,
        "by_frame": {
            frame: run_frame(grounder, frame, args.levels, args.episodes, tuple(args.image_size))
            for frame in POSITION_FRAMES
        },
    }
    figures["wall_s"] = round(time.perf_counter() - start, 1)
    print(json.dumps(figures, indent=1))


if __name__ == "__main__":
    main()
