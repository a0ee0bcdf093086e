"""Median ``plan_grasp`` time on synthetic level 1-3 table-top scenes (640x480, top-down wrist view).

Every object of every scene is planned with its ground-truth mask; the script prints the median and
90th-percentile wall time per call and, per category, how often a grasp was found.

    python -m benchmarks.perf.grasp_planner_speed --scenes 4 --level 3 --picture /tmp/grasps.png
"""

from __future__ import annotations

import argparse
import time
from collections import defaultdict
from pathlib import Path

import numpy as np

from grasping import compute_grasp_plan, draw_grasp
from grasping.synthetic import render, tabletop_scene, top_down_camera


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", type=int, default=3)
    parser.add_argument("--level", type=int, default=3, choices=(1, 2, 3))
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--picture", type=Path, default=None, help="save the first scene with its best grasps (PNG)")
    args = parser.parse_args(argv)

    intrinsics, camera_pose = top_down_camera()
    times: list[float] = []
    found: dict[str, list[bool]] = defaultdict(list)
    for scene_index in range(args.scenes):
        rng = np.random.default_rng(args.seed + scene_index)
        shapes = tabletop_scene(args.level, rng)
        view = render(shapes, intrinsics, camera_pose)
        picture = view.rgb
        for index, shape in enumerate(shapes):
            start = time.perf_counter()
            plan = compute_grasp_plan(view.mask(index), view.depth, intrinsics, camera_pose, rng=index)
            times.append(time.perf_counter() - start)
            found[shape.category].append(bool(plan.grasps))
            if plan.grasps and scene_index == 0:
                picture = draw_grasp(picture, plan.grasps[0], intrinsics, camera_pose, label=f"{index}")
        if args.picture is not None and scene_index == 0:
            import imageio.v3 as iio

            iio.imwrite(args.picture, picture)
            print(f"picture: {args.picture}")

    ms = np.array(times) * 1000
    print(f"plan_grasp over {len(ms)} objects in {args.scenes} level-{args.level} scenes (640x480):")
    print(f"  median {np.median(ms):.1f} ms, p90 {np.percentile(ms, 90):.1f} ms, max {ms.max():.1f} ms")
    for category, hits in sorted(found.items()):
        print(f"  {category:15s} grasp found {sum(hits)}/{len(hits)}")


if __name__ == "__main__":
    main()
