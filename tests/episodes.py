"""A whole env episode driven by a grounder through ``RGSAgent``, for tests that only need it to run."""

from __future__ import annotations

from typing import Any

from hifics_sim.agent import RGSAgent
from hifics_sim.env import HiFiCSGraspEnv


def run_episode(grounder: Any, level: int = 1, seed: int = 0, image_size: tuple[int, int] = (160, 120)):
    """(final info, steps taken) of one episode of ``grounder`` on a small level-``level`` scene."""
    agent = RGSAgent(grounder)
    env = HiFiCSGraspEnv(level=level, image_size=image_size)
    try:
        obs, info = env.reset(seed=seed)
        done, steps = False, 0
        while not done:
            obs, _, terminated, truncated, info = env.step(agent.act(obs, info))
            done, steps = terminated or truncated, steps + 1
    finally:
        env.close()
    return info, steps
