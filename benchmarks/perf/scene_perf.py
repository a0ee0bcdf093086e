"""Foundation figures: scene build time, wrist-camera render rates, physics step rate.

    python -m benchmarks.perf.scene_perf [--repeats 30]

Build: compiling the tabletop with the Panda (empty) and with every catalog object parked
(``TabletopWorld``). Renders: 640x480 wrist view of a settled level-3 scene, each modality on
its own, fast quality (no shadows/reflections/MSAA) and high quality. Physics: mj_step rate of
that scene with the arm holding ``observe``.
"""

from __future__ import annotations

import argparse
import statistics
import time

import hifics_sim  # noqa: F401  (selects headless EGL before mujoco loads)

# isort: split
import mujoco

from hifics_sim.rendering import CameraRenderer
from hifics_sim.robot import build_scene_spec
from hifics_sim.world import TabletopWorld
from scenes import sample_scene


def timed(function, repeats: int) -> float:
    samples = []
    for _ in range(repeats):
        start = time.perf_counter()
        function()
        samples.append(time.perf_counter() - start)
    return statistics.median(samples)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=30)
    args = parser.parse_args()

    build_scene_spec().compile()  # warm the observe-pose IK cache and the mesh file cache
    empty_build = timed(lambda: build_scene_spec().compile(), 3)
    start = time.perf_counter()
    world = TabletopWorld()
    world_build = time.perf_counter() - start
    scene_time = timed(lambda: sample_scene(3, 0, world=world), 3)
    rows = [
        ("build: Panda tabletop, empty (s)", empty_build),
        (f"build: TabletopWorld, all {len(world.assets)} objects parked (s)", world_build),
        ("level-3 scene: sample + settle + visibility (s)", scene_time),
    ]
    for quality in ("fast", "high"):
        with CameraRenderer(world.model, 640, 480, quality=quality) as renderer:
            renderer.set_geom_objects(world.scene_index_of_geoms())
            for modality in ("rgb", "depth", "segmentation"):
                flags = {key: key == modality for key in ("rgb", "depth", "segmentation")}
                seconds = timed(lambda: renderer.render(world.data, "wrist", **flags), args.repeats)  # noqa: B023
                rows.append((f"render {modality} 640x480, {quality} (fps)", 1.0 / seconds))
    steps = 2000
    start = time.perf_counter()
    mujoco.mj_step(world.model, world.data, nstep=steps)
    rows.append(("mj_step, level-3 scene (steps/s)", steps / (time.perf_counter() - start)))
    world.close()
    width = max(len(name) for name, _ in rows)
    for name, value in rows:
        print(f"{name:<{width}}  {value:10.2f}")


if __name__ == "__main__":
    main()
