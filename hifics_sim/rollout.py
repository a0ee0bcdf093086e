"""One episode of an agent in ``HiFiCS-Grasp-v0``, the loop every caller shares (the benchmark's workers,
the tests, the benchmarks' scripts), with recorders that watch it step by step."""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import gymnasium as gym
import numpy as np

from hifics_sim.scoring import GROUNDING


class Agent(Protocol):
    """What drives an episode: ``hifics_sim.agent.RGSAgent``, or anything with its ``act``."""

    def act(self, obs: dict[str, Any], info: dict[str, Any]) -> dict[str, np.ndarray]: ...


class Recorder(Protocol):
    """Watches an episode: each step's observation and info as the agent saw them, its action, and the
    observation and info the step returned (e.g. ``hifics_sim.bench.episode_pictures.EpisodePictures``)."""

    def on_step(
        self,
        obs: dict[str, Any],
        info: dict[str, Any],
        action: dict[str, np.ndarray],
        next_obs: dict[str, Any],
        next_info: dict[str, Any],
    ) -> None: ...


@dataclass(frozen=True)
class Rollout:
    """How an episode went: the final info, the steps taken, the agent's time in each phase and the
    episode's wall time (seconds), and with ``check_determinism`` whether the agent's first grounding
    round gave the same masks twice (else None)."""

    info: dict[str, Any]
    steps: int
    predict_s: float
    plan_s: float
    episode_s: float
    deterministic: bool | None = None


def run_episode(
    env: gym.Env,
    agent: Agent,
    seed: int,
    options: Mapping[str, Any] | None = None,
    recorders: Sequence[Recorder] = (),
    check_determinism: bool = False,
) -> Rollout:
    """Reset ``env`` to ``seed`` and ``options`` and step it with ``agent``'s actions to the episode's end.

    Args:
        env: a ``HiFiCSGraspEnv`` (or one with its spaces and phases).
        agent: gives each step's action.
        seed: the episode's seed.
        options: ``reset``'s options.
        recorders: each is told every step (``Recorder.on_step``).
        check_determinism: predict the first grounding round twice and compare the masks; the
            agent keeps the second answer, and only the second is timed.

    Returns:
        The ``Rollout``.
    """
    start = time.perf_counter()
    obs, info = env.reset(seed=seed, options=options)
    steps, predict_s, plan_s, deterministic = 0, 0.0, 0.0, None
    done = False
    while not done:
        first = None
        if check_determinism and deterministic is None and obs["phase"] == GROUNDING:
            first = agent.act(obs, info)
        tick = time.perf_counter()
        action = agent.act(obs, info)
        if first is not None:
            deterministic = bool(np.array_equal(first["mask"], action["mask"]))
        if obs["phase"] == GROUNDING:
            predict_s += time.perf_counter() - tick
        else:
            plan_s += time.perf_counter() - tick
        next_obs, _, terminated, truncated, next_info = env.step(action)
        for recorder in recorders:
            recorder.on_step(obs, info, action, next_obs, next_info)
        obs, info = next_obs, next_info
        done, steps = terminated or truncated, steps + 1
    return Rollout(info, steps, predict_s, plan_s, time.perf_counter() - start, deterministic)
