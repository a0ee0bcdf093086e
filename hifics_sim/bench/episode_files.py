"""Which episodes get pictures and clips, and the names of those files (light: no rendering imports)."""

from __future__ import annotations

import hashlib
import json
import re
from typing import Any

from grasping.planners import DEFAULT_PLANNER
from hifics_sim.bench.language import episode_suffix, is_absent
from hifics_sim.bench.plan import NOMINAL_LABEL

# ``--save-episodes``: "failures" saves every episode that missed SA or GA 100 and a sample of the
# others (each cell's first episode), "all" every episode, "none" none.
SAVE_EPISODES = ("failures", "all", "none")
PICTURES_FOLDER = "report/episodes"


# A grounder name kept as it is in file names: only these characters, and not ending as a hashed name does.
_PLAIN_NAME = re.compile(r"[A-Za-z0-9_-]+")
_DIGEST_END = re.compile(r"_[0-9a-f]{8}$")


def agent_stem(record: dict[str, Any]) -> str:
    """The part of ``episode_stem`` that names the agent and conditions: a plain grounder name (default planner,
    nominal conditions) as it is; anything else made file-safe and followed by 8 hex digits of a hash of the
    exact (grounder, planner, conditions), so that names that differ only where they are made file-safe
    (``pkg_mod:Cls`` and ``pkg.mod:Cls``, or a grounder "a_b" and grounder "a" with planner "b") differ."""
    grounder = record["grounder"]
    planner, conditions = record["planner"], record["conditions"]
    if (planner, conditions) == (DEFAULT_PLANNER, NOMINAL_LABEL):
        if _PLAIN_NAME.fullmatch(grounder) and not _DIGEST_END.search(grounder):
            return grounder
    parts = [grounder, *([planner] if planner != DEFAULT_PLANNER else [])]
    parts += [conditions] if conditions != NOMINAL_LABEL else []
    readable = "_".join(re.sub(r"[^A-Za-z0-9_-]+", "_", part) for part in parts)
    exact = json.dumps([grounder, planner, conditions]).encode("utf-8", "backslashreplace")
    return f"{readable}_{hashlib.sha256(exact).hexdigest()[:8]}"


def episode_stem(record: dict[str, Any]) -> str:
    """The file name stem of an episode's clip and pictures: agent and conditions (``agent_stem``), split,
    level, category, index (and the phrasing and target when they are not the default ones). The worker that
    writes the files and the report that links them both name them here."""
    category = record["category"].replace(" ", "_")
    suffix = episode_suffix(record)  # a novel-phrasing or absent-target episode on the same scene
    return f"{agent_stem(record)}_{record['split']}_L{record['level']}_{category}_{record['index']}" + (
        f"_{suffix}" if suffix else ""
    )


def failed(record: dict[str, Any]) -> bool:
    """Whether an episode fell short anywhere: an error, a mask not right on the minimal query, or no lift;
    for an absent target, any mask but the empty one."""
    if record["error"] is not None:
        return True
    if is_absent(record):
        return record["no_target_correct"] is not True
    return record["sa"] < 100 or record["ga"] < 100


def should_save(record: dict[str, Any], mode: str) -> bool:
    """Whether ``--save-episodes mode`` keeps the pictures of this (finished) episode."""
    if mode not in SAVE_EPISODES:
        raise ValueError(f"save_episodes must be one of {SAVE_EPISODES}, got {mode!r}")
    if mode == "none":
        return False
    return mode == "all" or failed(record) or record["index"] == 0
