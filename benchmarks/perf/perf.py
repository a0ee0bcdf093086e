"""Env performance against the floor set by MuJoCo itself on the same work.

    python -m benchmarks.perf.perf --out perf.json [--episodes 10]

Figures (medians over repeated runs in one process):
- ``reset_s`` per level, ``ground_step_s``, ``grasp_step_s``;
- ``episode_s``: an oracle episode at level 2 (reset, grounding step, agent's grasp planning,
  grasp step), the way ``hifics-bench`` runs it;
- ``raw_s``: the same episode's physics and rendering done by bare MuJoCo calls on the same
  compiled model — the episode's mj_step count replayed as one ``mj_step(nstep=...)`` call and its
  renders replayed with a bare ``mujoco.Renderer`` at the same sizes and modalities;
- ``overhead_ratio``: the median over episodes of episode time / its raw replay time, each pair
  measured back to back (a shared machine's speed drifts; pairing keeps the drift out of the
  ratio), with ``overhead_ratio_range`` (min, max); ``ik_solve_ms``; ``predict_ms`` per loadable
  grounder (a zoo grounder whose weights are not cached is skipped, in one printed line); ``peak_rss_mb``;
- ``conditions``: per robustness condition (``hifics_sim.conditions.single_changes``: nominal, then
  each non-default value alone) the median level-2 ``reset_s`` and ``render_s`` (one wrist
  observation, ``TabletopWorld.render_observation``: render plus sensor models), and their ratios
  to nominal; conditions and seeds interleaved, so machine drift hits every condition alike.
The counts come from wrapping ``mujoco.mj_step`` and ``CameraRenderer.render`` with counters
during a second run of each measured episode (same seed, so the same work); ``episode_s`` times
the first run, without counters.
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import resource
import statistics
import time
from pathlib import Path

# The env measured as hifics-bench workers run it: numpy's BLAS single-threaded (hifics_sim/bench/
# worker.py, worker_environment), set before numpy loads; torch keeps its threads for predict_ms.
# OPENBLAS_NUM_THREADS=2 python -m benchmarks.perf.perf measures numpy's default (a thread per core).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

# ruff: noqa: E402  (the imports below must follow the environment settings)
import hifics_sim  # noqa: F401  (selects headless EGL before mujoco loads)

# isort: split
import mujoco
import numpy as np

from grounding import available_grounders, load_grounder, uses_ground_truth
from grounding.models import uncached_checkpoints
from hifics_sim import rendering
from hifics_sim.agent import RGSAgent
from hifics_sim.conditions import single_changes
from hifics_sim.env import NO_GRASP, HiFiCSGraspEnv
from hifics_sim.robot import top_down_quaternion


class WorkCounter:
    """Records physics steps (with the state and controls they ran from) and renders while active.

    A new segment starts whenever the state was changed between two steps by something other than
    mj_step (a reset, objects moved by the env); its first state is snapshotted so the replay runs
    the same physics from the same state with the same controls.
    """

    def __init__(self) -> None:
        self.steps = 0
        self.calls: list[tuple[int, np.ndarray, int]] = []  # (segment, ctrl, nstep)
        self.snapshots: list[mujoco.MjData] = []
        self._last: tuple[float, np.ndarray] | None = None
        self.renders: collections.Counter = collections.Counter()
        self._mj_step = mujoco.mj_step
        self._render = rendering.CameraRenderer.render

    def __enter__(self) -> WorkCounter:
        counter = self
        original_step, original_render = self._mj_step, self._render

        def counted_step(model, data, nstep=1):
            counter.steps += nstep
            last = counter._last
            if last is None or last[0] != data.time or not np.array_equal(last[1], data.qpos):
                snapshot = mujoco.MjData(model)
                mujoco.mj_copyData(snapshot, model, data)
                counter.snapshots.append(snapshot)
            counter.calls.append((len(counter.snapshots) - 1, data.ctrl.copy(), nstep))
            result = original_step(model, data, nstep=nstep)
            counter._last = (data.time, data.qpos.copy())
            return result

        def counted_render(renderer, data, camera, rgb=True, depth=True, segmentation=True):
            counter.renders[(renderer.width, renderer.height, camera, rgb, depth, segmentation)] += 1
            return original_render(renderer, data, camera, rgb=rgb, depth=depth, segmentation=segmentation)

        mujoco.mj_step = counted_step
        rendering.CameraRenderer.render = counted_render
        return self

    def __exit__(self, *exc: object) -> None:
        mujoco.mj_step = self._mj_step
        rendering.CameraRenderer.render = self._render


def oracle_episode(env: HiFiCSGraspEnv, agent: RGSAgent, seed: int, level: int) -> dict[str, float]:
    start = time.perf_counter()
    obs, info = env.reset(seed=seed, options={"level": level})
    reset = time.perf_counter() - start
    t = time.perf_counter()
    obs, _, _, _, info = env.step(agent.act(obs, info))
    ground = time.perf_counter() - t
    action = agent.act(obs, info)
    t = time.perf_counter()
    env.step(action)
    grasp = time.perf_counter() - t
    return {"reset": reset, "ground": ground, "grasp": grasp, "episode": time.perf_counter() - start}


def raw_replay(model: mujoco.MjModel, counter: WorkCounter) -> float:
    """Bare MuJoCo: the episode's mj_step calls (same start states and controls) and renders."""
    replicas = []
    for snapshot in counter.snapshots:
        replica = mujoco.MjData(model)
        mujoco.mj_copyData(replica, model, snapshot)
        replicas.append(replica)
    renderers = {}
    for width, height, *_ in counter.renders:
        if (width, height) not in renderers:
            renderer = renderers[(width, height)] = mujoco.Renderer(model, height=height, width=width)
            # the env's fast settings: a bare Renderer draws shadows and reflections by default
            renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False
            renderer.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
    model.vis.quality.offsamples = 0
    data = replicas[-1]
    start = time.perf_counter()  # contexts exist already, as in the env after its first reset
    for segment, ctrl, nstep in counter.calls:
        replica = replicas[segment]
        replica.ctrl[:] = ctrl
        mujoco.mj_step(model, replica, nstep=nstep)
    for (width, height, camera, rgb, depth, segmentation), count in counter.renders.items():
        renderer = renderers[(width, height)]
        for _ in range(count):
            renderer.update_scene(data, camera=camera)
            if rgb:
                renderer.render()
            if depth:
                renderer.enable_depth_rendering()
                renderer.render()
                renderer.disable_depth_rendering()
            if segmentation:
                renderer.enable_segmentation_rendering()
                renderer.render()
                renderer.disable_segmentation_rendering()
    elapsed = time.perf_counter() - start
    for renderer in renderers.values():
        renderer.close()
    return elapsed


def condition_timings(env: HiFiCSGraspEnv, episodes: int) -> dict[str, dict[str, float]]:
    """Median reset and observation-render seconds per condition, and their ratios to nominal."""
    changes = single_changes()
    resets: dict[str, list[float]] = {c.label: [] for c in changes}
    renders: dict[str, list[float]] = {c.label: [] for c in changes}
    for k in range(episodes):
        for conditions in changes:
            start = time.perf_counter()
            env.reset(seed=2000 + k, options={"level": 2, "conditions": conditions})
            resets[conditions.label].append(time.perf_counter() - start)
            for _ in range(3):
                start = time.perf_counter()
                env.world.render_observation()
                renders[conditions.label].append(time.perf_counter() - start)
    nominal = changes[0].label
    reset_0, render_0 = statistics.median(resets[nominal]), statistics.median(renders[nominal])
    return {
        label: {
            "reset_s": statistics.median(resets[label]),
            "render_s": statistics.median(renders[label]),
            "reset_ratio": statistics.median(resets[label]) / reset_0,
            "render_ratio": statistics.median(renders[label]) / render_0,
        }
        for label in resets
    }


def print_figures(figures: dict) -> None:
    for key, value in figures.items():
        if key == "conditions":
            print(f"{'condition':<30} {'reset_s':>8} {'ratio':>6} {'render_s':>9} {'ratio':>6}")
            for label, row in value.items():
                print(
                    f"{label:<30} {row['reset_s']:8.3f} {row['reset_ratio']:6.2f} "
                    f"{row['render_s']:9.4f} {row['render_ratio']:6.2f}"
                )
            continue
        if isinstance(value, dict):
            value = ", ".join(f"{k}: {v:.3f}" if isinstance(v, float) else f"{k}: {v}" for k, v in value.items())
        elif isinstance(value, float):
            value = f"{value:.3f}"
        print(f"{key:<22} {value}")


def predict_times(obs: dict, info: dict, repeats: int, names: tuple[str, ...] | None = None) -> dict:
    """Median ``predict`` ms of each grounder (default: every registered one) on one observation, or why
    it was not measured. A zoo grounder whose default weights are not in the Hugging Face cache is skipped
    with one printed line: loading it would only fail, after the hub's retries when there is no network."""
    camera = {"intrinsics": obs["intrinsics"], "pose": obs["camera_pose"]}
    predict_ms: dict[str, float | str] = {}
    for name in available_grounders() if names is None else names:
        missing = uncached_checkpoints(name)
        if missing:
            print(f"perf: skipping {name}: not in the Hugging Face cache: {', '.join(missing)} (hf download ID)")
            predict_ms[name] = "skipped: weights not cached"
            continue
        try:
            grounder = load_grounder(name)
        except Exception as error:  # a grounder that needs weights this machine lacks
            predict_ms[name] = f"not loadable here: {type(error).__name__}"
            continue
        extra = {"target_mask": info["target_mask"]} if uses_ground_truth(grounder) else {}
        grounder.predict(obs["rgb"], obs["query"], depth=obs["depth"], camera=camera, **extra)  # warm-up
        times = []
        for _ in range(repeats):
            start = time.perf_counter()
            grounder.predict(obs["rgb"], obs["query"], depth=obs["depth"], camera=camera, **extra)
            times.append(time.perf_counter() - start)
        predict_ms[name] = 1000 * statistics.median(times)
    return predict_ms


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=10, help="repeats per figure (default 10)")
    parser.add_argument("--out", type=Path, default=None, help="write the figures as JSON")
    parser.add_argument(
        "--conditions-only", action="store_true", help="measure only the per-condition reset/render table"
    )
    args = parser.parse_args()
    if args.conditions_only:
        env = HiFiCSGraspEnv(level=1)
        env.reset(seed=0)  # warm caches outside the measurements
        figures = {"conditions": condition_timings(env, args.episodes)}
        env.close()
        print_figures(figures)
        if args.out:
            args.out.write_text(json.dumps(figures, indent=1))
        return

    # Without scene reuse: each episode's counted replay below must build its scene again, as the
    # timed run did, for bare MuJoCo to redo the same steps and renders.
    env = HiFiCSGraspEnv(level=1, reuse_scenes=False)
    agent = RGSAgent(load_grounder("oracle"))
    env.reset(seed=0)  # warm caches (observe IK, renderer) outside the measurements
    reset_s = {}
    for level in (1, 2, 3):
        times = []
        for k in range(args.episodes):
            start = time.perf_counter()
            env.reset(seed=1000 * level + k, options={"level": level})
            times.append(time.perf_counter() - start)
        reset_s[str(level)] = statistics.median(times)

    episodes, raws = [], []
    for k in range(args.episodes):
        episodes.append(oracle_episode(env, agent, 5000 + k, 2))
        # The same seed again (same scene, steps and renders) with the counters on, so their own
        # cost (state snapshots, control copies) stays out of episode_s.
        with WorkCounter() as counter:
            oracle_episode(env, agent, 5000 + k, 2)
        raws.append(raw_replay(env.world.model, counter))
    episode_s = statistics.median(e["episode"] for e in episodes)
    raw_s = statistics.median(raws)
    ratios = [e["episode"] / r for e, r in zip(episodes, raws, strict=True)]

    ik_times = []
    observe = env.world.model.key("observe").qpos.copy()
    rng = np.random.default_rng(0)
    for _ in range(50):
        target = np.array([rng.uniform(0.3, 0.65), rng.uniform(-0.25, 0.25), rng.uniform(0.03, 0.15)])
        start = time.perf_counter()
        env.executor.ik.solve(observe, target, top_down_quaternion(rng.uniform(-np.pi, np.pi)))
        ik_times.append(time.perf_counter() - start)

    obs, info = env.reset(seed=7, options={"level": 3})
    predict_ms = predict_times(obs, info, args.episodes)
    env.step({"mask": info["target_mask"].astype(np.uint8), "grasp": NO_GRASP.copy()})
    conditions = condition_timings(env, args.episodes)
    env.close()

    figures = {
        "reset_s": reset_s,
        "ground_step_s": statistics.median(e["ground"] for e in episodes),
        "grasp_step_s": statistics.median(e["grasp"] for e in episodes),
        "episode_s": episode_s,
        "raw_s": raw_s,
        "overhead_ratio": statistics.median(ratios),
        "overhead_ratio_range": [min(ratios), max(ratios)],
        "episode_physics_steps": counter.steps,
        "episode_renders": sum(counter.renders.values()),
        "ik_solve_ms": 1000 * statistics.median(ik_times),
        "predict_ms": predict_ms,
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        "blas_threads": os.environ["OPENBLAS_NUM_THREADS"],
        "conditions": conditions,
    }
    print_figures(figures)
    if args.out:
        args.out.write_text(json.dumps(figures, indent=1))


if __name__ == "__main__":
    main()
