"""A whole env episode driven by a grounder through ``RGSAgent``, for tests that only need it to run."""

from __future__ import annotations

from typing import Any

from hifics_sim.agent import RGSAgent
from hifics_sim.env import HiFiCSGraspEnv
from hifics_sim.rollout import run_episode as rollout


def run_episode(grounder: Any, level: int = 1, seed: int = 0, image_size: tuple[int, int] = (160, 120)):
    """(final info, steps taken) of one episode of ``grounder`` on a small level-``level`` scene."""
    env = HiFiCSGraspEnv(level=level, image_size=image_size)
    try:
        episode = rollout(env, RGSAgent(grounder), seed)
    finally:
        env.close()
    return episode.info, episode.steps
