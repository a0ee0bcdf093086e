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
from hifics_sim.rollout import run_episode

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


class SoakPolicy:
    """An agent for one soak episode: the oracle, random actions, an adversarial policy, or the oracle
    after a malformed action that must raise ``ValueError`` and leave the episode usable."""

    def __init__(self, name: str, env: HiFiCSGraspEnv, oracle: RGSAgent, rng: np.random.Generator, tally) -> None:
        self.name, self._env, self._oracle, self._rng, self._tally = name, env, oracle, rng, tally
        self.problems: list[str] = []

    def act(self, obs: dict, info: dict) -> dict:
        if self.name == "oracle":
            return self._oracle.act(obs, info)
        if self.name == "random":
            return self._env.action_space.sample()
        if self.name == "malformed":
            try:
                self._env.step(MALFORMED[int(self._rng.integers(len(MALFORMED)))])
                self.problems.append("a malformed action was accepted")
            except ValueError:
                self._tally["malformed_rejected"] += 1
            return self._oracle.act(obs, info)
        return adversarial_action(self.name, obs, info, self._env, self._rng)


class FiniteObservations:
    """A recorder counting the observations with a NaN or inf depth or camera pose."""

    def __init__(self) -> None:
        self.count = 0

    def on_step(self, obs: dict, info: dict, action: dict, next_obs: dict, next_info: dict) -> None:
        if not np.all(np.isfinite(next_obs["depth"])) or not np.all(np.isfinite(next_obs["camera_pose"])):
            self.count += 1


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--image-size", type=int, nargs=2, default=(320, 240), metavar=("W", "H"))
    args = parser.parse_args()

    rng = np.random.default_rng(args.seed)
    env = HiFiCSGraspEnv(level=1, image_size=tuple(args.image_size))
    env.action_space.seed(args.seed)
    oracle = RGSAgent(load_grounder("oracle"))
    tally: collections.Counter = collections.Counter()
    crashes: list[str] = []
    finite = FiniteObservations()
    baseline = None
    start = time.perf_counter()
    for episode in tqdm(range(args.episodes), unit="episode"):
        if episode == 20:
            baseline = rss_mb()  # after warm-up: caches and renderers exist
        policy = SoakPolicy(POLICIES[int(rng.integers(len(POLICIES)))], env, oracle, rng, tally)
        level = int(rng.integers(1, 4))
        try:
            info = run_episode(env, policy, int(rng.integers(2**31 - 1)), {"level": level}, [finite]).info
            crashes.extend(f"episode {episode}: {problem}" for problem in policy.problems)
            tally[f"{policy.name}:ga={info['ga']:.0f}:{info['failure']}"] += 1
        except Exception as error:  # the soak's whole point: count anything unexpected
            crashes.append(f"episode {episode} ({policy.name}, level {level}): {type(error).__name__}: {error}")
    nan_observations = finite.count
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
