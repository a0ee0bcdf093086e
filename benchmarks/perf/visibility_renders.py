"""A scene's visibility check with the "alone" renders shared by objects whose image boxes are disjoint, against
one render per object, side by side.

Scene sampling measures each object's visible fraction from ``observe`` (``TabletopWorld.visible_fractions``:
its pixels in the scene / its pixels rendered alone). This script samples held-out level-3 scenes (15 objects)
and computes the fractions both ways, alternating which goes first: the shared renders (the code now) and one
render per object (the code before it, rebuilt here from ``_render_only``). Prints the medians and the renders
per scene, and checks that both ways give the same fractions.

    python -m benchmarks.perf.visibility_renders --scenes 8
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # as hifics-bench workers run (bench/worker.py)

# ruff: noqa: E402  (the imports below must follow the environment settings)
import mujoco
import numpy as np

from benchmarks.heldout import held_out_seed
from hifics_sim.world import WRIST_CAMERA, TabletopWorld, _disjoint_groups
from scenes import sample_scene


def fractions_one_by_one(world: TabletopWorld) -> np.ndarray:
    """``visible_fractions`` as it was: an alone render for every object."""
    renderer = world._visibility_renderer
    renderer.set_geom_objects(world.scene_index_of_geoms())
    together = renderer.render(world.data, WRIST_CAMERA, rgb=False, depth=False).segmentation
    fractions = np.zeros(len(world.active))
    for k in range(len(world.active)):
        total = int((world._render_only(renderer, [k]) == k).sum())
        fractions[k] = (together == k).sum() / total if total else 0.0
    mujoco.mj_forward(world.model, world.data)
    return fractions


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", type=int, default=8)
    parser.add_argument("--repeats", type=int, default=3, help="timed checks per scene and way")
    args = parser.parse_args(argv)
    world = TabletopWorld()
    times: dict[str, list[float]] = {"one by one": [], "shared": []}
    renders, same = [], True
    try:
        for k in range(args.scenes):
            sample_scene(3, held_out_seed(3, k), world=world)
            mujoco.mj_kinematics(world.model, world.data)
            mujoco.mj_camlight(world.model, world.data)
            renders.append(1 + len(_disjoint_groups(world._image_boxes(world._visibility_renderer))))
            mujoco.mj_forward(world.model, world.data)
            results = {}
            for repeat in range(args.repeats):
                for way in ("shared", "one by one") if (k + repeat) % 2 == 0 else ("one by one", "shared"):
                    start = time.perf_counter()
                    results[way] = world.visible_fractions() if way == "shared" else fractions_one_by_one(world)
                    times[way].append(time.perf_counter() - start)
            same &= bool(np.array_equal(results["shared"], results["one by one"]))
    finally:
        world.close()
    before, now = statistics.median(times["one by one"]), statistics.median(times["shared"])
    print(
        f"{args.scenes} level-3 scenes x {args.repeats}, 15 objects, {renders} renders per check shared (16 one by one), interleaved:"
    )
    print(f"  one alone render per object: median {before:.4f} s per visibility check")
    print(f"  shared alone renders:        median {now:.4f} s per visibility check  ({before / now:.2f}x faster)")
    print(f"  same visible fractions: {same}")


if __name__ == "__main__":
    main()
