"""Which episodes get pictures and clips, and the names of those files (light: no rendering imports)."""

from __future__ import annotations

import re
from typing import Any

from grasping.planners import DEFAULT_PLANNER
from hifics_sim.bench.language import episode_suffix, is_absent
from hifics_sim.bench.plan import NOMINAL_LABEL

# ``--save-episodes``: "failures" saves every episode that missed SA or GA 100 and a sample of the
# others (each cell's first episode), "all" every episode, "none" none.
SAVE_EPISODES = ("failures", "all", "none")
PICTURES_FOLDER = "report/episodes"


def episode_stem(record: dict[str, Any]) -> str:
    """The file name stem of an episode's clip and pictures: agent, conditions, split, level, category, index
    (and the phrasing and target when they are not the default ones)."""
    name = re.sub(r"[^A-Za-z0-9_-]+", "_", record["grounder"])
    planner = record.get("planner", DEFAULT_PLANNER)
    if planner != DEFAULT_PLANNER:
        name += "_" + re.sub(r"[^A-Za-z0-9_-]+", "_", planner)
    conditions = record.get("conditions", NOMINAL_LABEL)
    if conditions != NOMINAL_LABEL:
        name += "_" + re.sub(r"[^A-Za-z0-9_-]+", "_", conditions)
    category = record["category"].replace(" ", "_")
    suffix = episode_suffix(record)  # a novel-phrasing or absent-target episode on the same scene
    return f"{name}_{record['split']}_L{record['level']}_{category}_{record['index']}" + (
        f"_{suffix}" if suffix else ""
    )


def failed(record: dict[str, Any]) -> bool:
    """Whether an episode fell short anywhere: an error, a mask not right on the minimal query, or no lift;
    for an absent target, any mask but the empty one."""
    if record["error"] is not None:
        return True
    if is_absent(record):
        return record.get("no_target_correct") is not True
    return record["sa"] < 100 or record["ga"] < 100


def should_save(record: dict[str, Any], mode: str) -> bool:
    """Whether ``--save-episodes mode`` keeps the pictures of this (finished) episode."""
    if mode not in SAVE_EPISODES:
        raise ValueError(f"save_episodes must be one of {SAVE_EPISODES}, got {mode!r}")
    if mode == "none":
        return False
    return mode == "all" or failed(record) or record["index"] == 0
