"""Which episodes get pictures and clips, and the names of those files (light: no rendering imports)."""

from __future__ import annotations

import re
from typing import Any

from grasping.planners import DEFAULT_PLANNER
from hifics_sim.bench.plan import NOMINAL_LABEL

# ``--save-episodes``: "failures" saves every episode that missed SA or GA 100 and a sample of the
# others (each cell's first episode), "all" every episode, "none" none.
SAVE_EPISODES = ("failures", "all", "none")
PICTURES_FOLDER = "report/episodes"


def episode_stem(record: dict[str, Any]) -> str:
    """The file name stem of an episode's clip and pictures: agent, conditions, split, level, category, index."""
    name = re.sub(r"[^A-Za-z0-9_-]+", "_", record["grounder"])
    planner = record.get("planner", DEFAULT_PLANNER)
    if planner != DEFAULT_PLANNER:
        name += "_" + re.sub(r"[^A-Za-z0-9_-]+", "_", planner)
    conditions = record.get("conditions", NOMINAL_LABEL)
    if conditions != NOMINAL_LABEL:
        name += "_" + re.sub(r"[^A-Za-z0-9_-]+", "_", conditions)
    category = record["category"].replace(" ", "_")
    return f"{name}_{record['split']}_L{record['level']}_{category}_{record['index']}"


def failed(record: dict[str, Any]) -> bool:
    """Whether an episode fell short anywhere: an error, a mask not right on the minimal query, or no lift."""
    return record["error"] is not None or record["sa"] < 100 or record["ga"] < 100


def should_save(record: dict[str, Any], mode: str) -> bool:
    """Whether ``--save-episodes mode`` keeps the pictures of this (finished) episode."""
    if mode not in SAVE_EPISODES:
        raise ValueError(f"save_episodes must be one of {SAVE_EPISODES}, got {mode!r}")
    if mode == "none":
        return False
    return mode == "all" or failed(record) or record["index"] == 0
