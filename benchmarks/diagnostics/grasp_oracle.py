"""GA with ground-truth masks: the grasp pipeline's upper bound.

Runs the user's code path — ``HiFiCS-Grasp-v0`` + ``RGSAgent(oracle)`` (mask -> point cloud ->
grasp planner -> mink IK executor) — over levels 1-3 x the five categories x the object splits
and prints GA per category, level and split, the failures by reason x category and by object,
and the median time per grasp attempt. ``--pictures DIR`` saves one picture per failure kind
(the wrist view with the chosen grasp over a strip of the execution).

    python -m benchmarks.diagnostics.grasp_oracle --per-cell 7 --out grasp_oracle.json [--picture docs/grasp.png]
    python -m benchmarks.diagnostics.grasp_oracle --per-cell 7 --objects seen novel-instance novel-class \\
        --pictures fails/
    python -m benchmarks.diagnostics.grasp_oracle --conditions depth_noise=d455   # the same scenes, noisy depth
    python -m benchmarks.diagnostics.grasp_oracle --planner contact-graspnet      # another registered grasp planner
"""

from __future__ import annotations

import argparse
import collections
import json
import statistics
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from assets import CATEGORIES, SPLITS
from grasping.planners import DEFAULT_PLANNER, load_grasp_planner
from grounding import load_grounder
from hifics_sim.agent import RGSAgent
from hifics_sim.conditions import Conditions, parse_assignments
from hifics_sim.env import HiFiCSGraspEnv
from hifics_sim.rollout import run_episode


def oracle_episode(env: HiFiCSGraspEnv, agent: RGSAgent, split: str, level: int, category: str, seed: int) -> dict:
    options = {"level": level, "target_category": category, "objects": split}
    info = run_episode(env, agent, seed, options).info
    return {
        "split": split,
        "level": level,
        "category": category,
        "seed": seed,
        "name": info["target_name"],
        "variant": info["target_variant"],
        "ga": info["ga"],
        "failure": agent.failure(info),
        "detail": info["grasp_detail"],
        "grasp_s": info["timings"].grasp_s,
        "plan_failure": agent.last_plan.failure if agent.last_plan else None,
    }


def picture(path: Path, row: dict, conditions: Conditions, planner: str) -> None:
    """The chosen grasp drawn over the wrist view, then a strip of the execution (overview camera)."""
    from grasping import draw_grasp
    from hifics_sim.figures import hstack_images, label, save_png
    from hifics_sim.rendering import CameraRenderer

    level, category, seed = row["level"], row["category"], row["seed"]
    env = HiFiCSGraspEnv(level=level, conditions=conditions)
    agent = RGSAgent(load_grounder("oracle"), planner=load_grasp_planner(planner), seed=seed)
    obs, info = env.reset(seed=seed, options={"level": level, "target_category": category, "objects": row["split"]})
    obs, _, _, _, info = env.step(agent.act(obs, info))
    action = agent.act(obs, info)
    wrist = obs["rgb"]
    if agent.last_plan.grasps:
        grasp = agent.last_plan.grasps[0]
        wrist = draw_grasp(wrist, grasp, obs["intrinsics"], obs["camera_pose"], label=info["target_variant"])
    frames: list[tuple[str, np.ndarray]] = []
    renderer = CameraRenderer(env.world.model, 320, 240)
    renderer.set_geom_objects(env.world.scene_index_of_geoms())
    seen: set[str] = set()

    def capture(data, phase: str) -> None:
        # the first frame of each phase, and the end of the hold
        if phase not in seen or phase == "hold":
            seen.add(phase)
            image = renderer.render(data, "overview", depth=False, segmentation=False).rgb
            if phase == "hold" and frames and frames[-1][0] == "hold":
                frames[-1] = (phase, image)
            else:
                frames.append((phase, image))

    env.executor.frame_callback = capture
    _, _, _, _, info = env.step(action)
    if not frames:  # nothing was executed (unreachable, no points): show the final state
        frames.append(
            ("not executed", renderer.render(env.world.data, "overview", depth=False, segmentation=False).rgb)
        )
    strip = hstack_images([label(image, name) for name, image in frames], height=240)
    top = label(wrist, f"GA={info['ga']:.0f}  {info['failure'] or 'lifted and held'}  {info['grasp_detail']}")
    top = hstack_images([top], height=240)
    width = max(top.shape[1], strip.shape[1])
    canvas = np.full((480, width, 3), 30, dtype=np.uint8)
    canvas[:240, : top.shape[1]] = top
    canvas[240:, : strip.shape[1]] = strip
    save_png(str(path), canvas)
    renderer.close()
    env.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--per-cell", type=int, default=7, help="episodes per (level, category) cell (default 7)")
    parser.add_argument("--seed", type=int, default=0, help="base seed (default 0)")
    parser.add_argument("--out", type=Path, default=None, help="write every episode and the summary as JSON")
    parser.add_argument("--picture", type=Path, default=None, help="also save a grasp picture + execution strip")
    parser.add_argument(
        "--pictures", type=Path, default=None, metavar="DIR",
        help="save one picture per failure kind (reason x category) into DIR",
    )  # fmt: skip
    parser.add_argument(
        "--objects", nargs="+", default=["seen"], choices=SPLITS, help="object splits of the targets (default seen)"
    )
    parser.add_argument(
        "--planner", default=DEFAULT_PLANNER,
        help=f"grasp planner: a registered name or 'package.module:Class' (default {DEFAULT_PLANNER})",
    )  # fmt: skip
    parser.add_argument(
        "--conditions", nargs="*", default=[], metavar="NAME=VALUE",
        help="robustness conditions (hifics_sim.conditions), e.g. depth_noise=d455; default: nominal",
    )  # fmt: skip
    args = parser.parse_args()
    try:
        conditions = Conditions.from_mapping(parse_assignments(args.conditions))
    except ValueError as error:
        parser.error(str(error))

    try:
        sampler = load_grasp_planner(args.planner)
    except (ValueError, ImportError) as error:
        parser.error(str(error))
    env = HiFiCSGraspEnv(level=1, conditions=conditions)
    agent = RGSAgent(load_grounder("oracle"), planner=sampler)
    if not 1 <= args.per_cell <= 100:
        parser.error(f"--per-cell must be in 1..100, got {args.per_cell}")
    # Distinct seeds per (base seed, split, level, category, k): one digit block each.
    jobs = [
        (split, lvl, cat, 100_000 * args.seed + 10_000 * SPLITS.index(split) + 1000 * lvl + 100 * c + k)
        for split in args.objects
        for lvl in (1, 2, 3)
        for c, cat in enumerate(CATEGORIES)
        for k in range(args.per_cell)
    ]
    results = []
    start = time.perf_counter()
    with tqdm(jobs, unit="episode") as bar:
        for split, level, category, seed in bar:
            agent.seed = seed
            results.append(oracle_episode(env, agent, split, level, category, seed))
            ga = np.mean([r["ga"] for r in results])
            bar.set_postfix(GA=f"{ga:.1f}")
    env.close()

    def ga_of(rows):
        return 100.0 * np.mean([r["ga"] == 100.0 for r in rows]) if rows else float("nan")

    failed = [r for r in results if r["failure"]]
    summary = {
        "planner": args.planner,
        "conditions": conditions.as_dict(),
        "objects": args.objects,
        "seed": args.seed,
        "episodes": len(results),
        "ga_overall": ga_of(results),
        "ga_by_category": {c: ga_of([r for r in results if r["category"] == c]) for c in CATEGORIES},
        "ga_by_level": {str(lv): ga_of([r for r in results if r["level"] == lv]) for lv in (1, 2, 3)},
        "ga_by_split": {s: ga_of([r for r in results if r["split"] == s]) for s in args.objects},
        "failures": dict(collections.Counter(r["failure"] for r in failed)),
        "failures_by_category": {
            c: dict(collections.Counter(r["failure"] for r in failed if r["category"] == c)) for c in CATEGORIES
        },
        "failures_by_object": {
            name: dict(collections.Counter(r["failure"] for r in failed if r["name"] == name))
            for name in sorted({r["name"] for r in failed})
        },
        "median_grasp_s": statistics.median(r["grasp_s"] for r in results),
        "wall_s": time.perf_counter() - start,
    }
    print(
        f"planner: {args.planner}   conditions: {conditions.label}   objects: {' '.join(args.objects)}   "
        f"episodes: {summary['episodes']}   GA overall: {summary['ga_overall']:.1f}"
    )
    print("GA by category: " + ", ".join(f"{c} {v:.1f}" for c, v in summary["ga_by_category"].items()))
    print("GA by level:    " + ", ".join(f"L{lv} {v:.1f}" for lv, v in summary["ga_by_level"].items()))
    print("GA by split:    " + ", ".join(f"{s} {v:.1f}" for s, v in summary["ga_by_split"].items()))
    print(f"failures: {summary['failures']}")
    for category, counts in summary["failures_by_category"].items():
        if counts:
            print(f"  {category}: {counts}")
    print("failures by object: " + "; ".join(f"{n} {c}" for n, c in summary["failures_by_object"].items()))
    for r in failed:
        print(f"  L{r['level']} {r['split']} seed {r['seed']} {r['variant']}: {r['failure']} ({r['detail']})")
    print(
        f"median time per grasp attempt: {summary['median_grasp_s']:.2f} s   total wall time: {summary['wall_s']:.0f} s"
    )
    if args.out:
        args.out.write_text(json.dumps({"summary": summary, "episodes": results}, indent=1))
    if args.picture:
        executed = ("missed", "slipped", "collision")
        ordered = sorted(failed, key=lambda r: r["failure"] not in executed)
        picture(args.picture, results[0], conditions, args.planner)
        if ordered:
            picture(args.picture.with_name(args.picture.stem + "_failure.png"), ordered[0], conditions, args.planner)
    if args.pictures:
        args.pictures.mkdir(parents=True, exist_ok=True)
        kinds = {}
        for r in failed:
            kinds.setdefault((r["failure"], r["category"]), r)
        for (reason, category), row in tqdm(sorted(kinds.items()), desc="failure pictures", unit="picture"):
            name = f"{reason}_{category.replace(' ', '_')}_{row['seed']}.png"
            picture(args.pictures / name, row, conditions, args.planner)
        print(f"{len(kinds)} failure pictures in {args.pictures}")


if __name__ == "__main__":
    main()
