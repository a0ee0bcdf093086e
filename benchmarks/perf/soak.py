"""Soak test: many episodes of oracle, random and adversarial actions; nothing may crash or leak.

    python -m benchmarks.perf.soak --episodes 1000 [--image-size 320 240]

Per episode the policy is drawn from: oracle (RGSAgent with the ground-truth mask), random
(``action_space.sample()``), empty masks, full masks, unreachable grasps (far corner, hand
pointing up), colliding grasps (into the table), extreme widths (0 and 0.08), and malformed
actions (which must raise ``ValueError`` and leave the episode usable). Prints the tally:
crashes (any other exception), observations with NaN, RSS growth after warm-up.
"""

from __future__ import annotations

import argparse
import collections
import time

import numpy as np
from tqdm import tqdm

from grounding import load_grounder
from hifics_sim.agent import RGSAgent
from hifics_sim.env import NO_GRASP, HiFiCSGraspEnv

POLICIES = ("oracle", "random", "empty_mask", "full_mask", "unreachable", "colliding", "extreme_width", "malformed")


def rss_mb() -> float:
    with open("/proc/self/status") as status:
        for line in status:
            if line.startswith("VmRSS"):
                return int(line.split()[1]) / 1024
    raise RuntimeError("no VmRSS in /proc/self/status")


def adversarial_action(policy: str, obs: dict, info: dict, env: HiFiCSGraspEnv, rng: np.random.Generator) -> dict:
    shape = info["target_mask"].shape
    grasp = NO_GRASP.copy()
    if policy == "unreachable":
        grasp = np.array([0.81, 0.40, 0.0, 0.0, 0.0, 0.0, 1.0, 0.08], np.float32)
    elif policy == "colliding":
        grasp = np.array([0.48, 0.0, -0.02, 0.0, 1.0, 0.0, 0.0, 0.08], np.float32)
    elif policy == "extreme_width":
        grasp = np.array([0.48, rng.uniform(-0.2, 0.2), 0.05, 0.0, 1.0, 0.0, 0.0, rng.choice([0.0, 0.08])], np.float32)
    mask = np.ones(shape, np.uint8) if policy == "full_mask" else np.zeros(shape, np.uint8)
    return {"mask": mask, "grasp": grasp}


MALFORMED = (
    {"mask": "nope", "grasp": NO_GRASP},
    {"mask": None, "grasp": NO_GRASP},
    {"grasp": NO_GRASP},
)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--image-size", type=int, nargs=2, default=(320, 240), metavar=("W", "H"))
    args = parser.parse_args()

    rng = np.random.default_rng(args.seed)
    env = HiFiCSGraspEnv(level=1, image_size=tuple(args.image_size))
    env.action_space.seed(args.seed)
    agent = RGSAgent(load_grounder("oracle"))
    tally: collections.Counter = collections.Counter()
    crashes: list[str] = []
    nan_observations = 0
    baseline = None
    start = time.perf_counter()
    for episode in tqdm(range(args.episodes), unit="episode"):
        if episode == 20:
            baseline = rss_mb()  # after warm-up: caches and renderers exist
        policy = POLICIES[int(rng.integers(len(POLICIES)))]
        level = int(rng.integers(1, 4))
        try:
            obs, info = env.reset(seed=int(rng.integers(2**31 - 1)), options={"level": level})
            done = False
            while not done:
                if policy == "oracle":
                    action = agent.act(obs, info)
                elif policy == "random":
                    action = env.action_space.sample()
                elif policy == "malformed":
                    try:
                        env.step(MALFORMED[int(rng.integers(len(MALFORMED)))])
                        crashes.append(f"episode {episode}: a malformed action was accepted")
                    except ValueError:
                        tally["malformed_rejected"] += 1
                    action = agent.act(obs, info)
                else:
                    action = adversarial_action(policy, obs, info, env, rng)
                obs, _, done, _, info = env.step(action)
                if not np.all(np.isfinite(obs["depth"])) or not np.all(np.isfinite(obs["camera_pose"])):
                    nan_observations += 1
            tally[f"{policy}:ga={info['ga']:.0f}:{info['failure']}"] += 1
        except Exception as error:  # the soak's whole point: count anything unexpected
            crashes.append(f"episode {episode} ({policy}, level {level}): {type(error).__name__}: {error}")
    growth = rss_mb() - baseline if baseline is not None else float("nan")
    env.close()
    print(f"episodes: {args.episodes}  wall time: {time.perf_counter() - start:.0f} s")
    print(f"crashes: {len(crashes)}  NaN observations: {nan_observations}  RSS growth after warm-up: {growth:.1f} MB")
    for line in crashes[:10]:
        print("  ", line)
    for key, count in sorted(tally.items()):
        print(f"  {key}: {count}")


if __name__ == "__main__":
    main()
