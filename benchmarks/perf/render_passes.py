"""A 5-view observation rendered with depth and segmentation in one pass, against the separate passes, side by side.

Resets ``HiFiCS-Grasp-v0`` (level 3, 5 views, 640x480) on held-out seeds and renders each scene's five
observation views (``HiFiCSGraspEnv._render_views``: what a reset renders) both ways, alternating which
goes first: ``CameraRenderer.fuse_passes`` on (RGB pass, then one depth pass whose ID-colour buffer is also
read as the segmentation) and off (RGB, depth and segmentation passes, as before). Prints the medians per
5-view render and checks that every view's RGB, depth and segmentation are equal bit for bit.

    python -m benchmarks.perf.render_passes --scenes 8
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # as hifics-bench workers run (bench/worker.py)

# ruff: noqa: E402  (the imports below must follow the environment settings)
import numpy as np

from benchmarks.heldout import held_out_seed
from hifics_sim.env import HiFiCSGraspEnv
from hifics_sim.rendering import CameraFrame


def same_frames(a: list[CameraFrame], b: list[CameraFrame]) -> bool:
    return all(
        np.array_equal(x.rgb, y.rgb)
        and np.array_equal(x.depth, y.depth)
        and np.array_equal(x.segmentation, y.segmentation)
        for x, y in zip(a, b, strict=True)
    )


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", type=int, default=8)
    parser.add_argument("--repeats", type=int, default=3, help="timed renders per scene and way")
    args = parser.parse_args(argv)
    env = HiFiCSGraspEnv(level=3, views=5)
    renderer = env.world.renderer
    times: dict[bool, list[float]] = {False: [], True: []}
    same = True
    try:
        for k in range(args.scenes):
            env.reset(seed=held_out_seed(3, k))
            frames = {}
            for repeat in range(args.repeats):
                for fused in (True, False) if (k + repeat) % 2 == 0 else (False, True):
                    renderer.fuse_passes = fused
                    start = time.perf_counter()
                    frames[fused] = env._render_views()
                    times[fused].append(time.perf_counter() - start)
            same &= same_frames(frames[True], frames[False])
    finally:
        renderer.fuse_passes = True
        env.close()
    separate, fused = statistics.median(times[False]), statistics.median(times[True])
    print(f"{args.scenes} level-3 scenes x {args.repeats}, 5 views at 640x480, interleaved:")
    print(f"  3 passes (rgb, depth, segmentation): median {separate:.3f} s per 5-view render")
    print(
        f"  2 passes (rgb, depth + segmentation): median {fused:.3f} s per 5-view render  ({separate / fused:.2f}x faster)"
    )
    print(f"  same rgb, depth and segmentation in every view: {same}")


if __name__ == "__main__":
    main()
