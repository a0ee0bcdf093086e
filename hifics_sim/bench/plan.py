"""What a benchmark run is: its config, the episodes it consists of, and their seeds.

A cell is (level, target category), per object split (``seen``, ``novel-instance``,
``novel-class``: where the target comes from) and per phrasing (``seen``, ``novel``: the words of
the requests, ``scenes.language``). With ``absent_share`` > 0 some of a cell's scenes also get an
absent-target episode (a request for an object that is not there), scored apart from SA and GA. Every grounder gets the same episodes: an
episode's scene depends only on the run seed, the split, the level, the category and the
episode's index in its cell, so grounders are compared on identical scenes.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable
from dataclasses import asdict, dataclass, field, fields
from typing import Any

import numpy as np

from assets import CATEGORIES, SPLITS
from assets.catalog import catalog_version
from grasping.planners import DEFAULT_PLANNER
from scenes import LEVELS
from scenes.attributes import POSITION_FRAMES
from scenes.language import PHRASINGS

# The grounders a run without --grounder uses, those of them that are registered and load here.
DEFAULT_GROUNDERS: tuple[str, ...] = ("oracle", "hifics-sim")
NOMINAL_LABEL = "nominal"  # hifics_sim.conditions.NOMINAL.label
PAPER_IMAGE_SIZE = (640, 480)
# What the paper protocol's episode count aims at: Ov-SA within +-3 points and Ov-GA within +-5 (95 %
# intervals over all of a grounder's episodes, every object split together) for a grounder like hifics-sim.
SA_HALF_WIDTH_TARGET = 3.0
GA_HALF_WIDTH_TARGET = 5.0
PAPER_EPISODES_PER_CELL = 15


@dataclass(frozen=True)
class Protocol:
    """A named preset of the settings that decide a run's size; explicit options override it."""

    name: str
    views: int
    episodes_per_cell: int
    description: str


PROTOCOLS = {
    protocol.name: protocol
    for protocol in (
        # 4 x 45 cells = 180 one-view episodes per grounder: 75 s for oracle + hifics-sim on 2 cores.
        Protocol("quick", views=1, episodes_per_cell=4, description="1 view, 4 episodes per cell: a quick look"),
        # The count comes from hifics-sim's measured per-episode spread (benchmarks/diagnostics/episodes_needed.py):
        # the larger of the counts SA's +-3 and GA's +-5 targets need, over the run's 45 cells.
        Protocol(
            "paper",
            views=5,
            episodes_per_cell=PAPER_EPISODES_PER_CELL,
            description=f"the paper's 5 views, {PAPER_EPISODES_PER_CELL} episodes per cell: Ov-SA within about "
            f"+-{SA_HALF_WIDTH_TARGET:g} and Ov-GA within +-{GA_HALF_WIDTH_TARGET:g} points for a grounder like hifics-sim",
        ),
    )
}
# hifics-bench's default (BenchConfig's own defaults stay the quick protocol's: a config built in Python is
# small unless it says otherwise). The paper protocol of the default grounders: 8 min on 2 cores.
DEFAULT_PROTOCOL = "paper"
DEFAULT_EPISODES_PER_CELL = PROTOCOLS["quick"].episodes_per_cell


@dataclass(frozen=True)
class BenchConfig:
    """Everything that decides a run's episodes and outcomes (not how they are executed)."""

    grounders: tuple[str, ...]
    objects: tuple[str, ...] = SPLITS  # object splits, each a set of cells
    levels: tuple[int, ...] = LEVELS
    categories: tuple[str, ...] = CATEGORIES
    episodes_per_cell: int = DEFAULT_EPISODES_PER_CELL
    seed: int = 0
    views: int = 1
    protocol: str = "quick"  # the preset the run started from; views and episodes_per_cell say what ran
    image_size: tuple[int, int] = PAPER_IMAGE_SIZE
    # The object catalog's content hash: the same seed gives other scenes on another catalog.
    catalog: str = field(default_factory=catalog_version)
    # Condition sets (``hifics_sim.conditions.Conditions.label``: "nominal", "lighting=dark", ...),
    # each a set of cells over the same scenes, so differences from nominal are paired.
    conditions: tuple[str, ...] = (NOMINAL_LABEL,)
    # Asset packs as (folder, content hash): their objects join the catalog's.
    object_packs: tuple[tuple[str, str], ...] = ()
    # Grasp planners (``grasping.planners`` names or 'module:Class'): every grounder runs with each.
    grasp_planners: tuple[str, ...] = (DEFAULT_PLANNER,)
    # Keyword arguments of grounders as (grounder, key, JSON value), sorted: ``--grounder-arg NAME:KEY=VALUE``.
    grounder_args: tuple[tuple[str, str, str], ...] = ()
    # Where the grounders run ("cpu" or "cuda"; ``--device auto`` is resolved before it is recorded).
    device: str = "cpu"
    # The request vocabularies (``scenes.language.PHRASINGS``), each a set of cells over the same scenes.
    phrasings: tuple[str, ...] = ("seen",)
    # Absent-target episodes per cell, as a share of episodes_per_cell (rounded up), on the cell's first scenes.
    absent_share: float = 0.0
    # The frame of position words (``scenes.attributes.POSITION_FRAMES``): "robot", or "camera" (each view's image).
    position_frame: str = "robot"

    def __post_init__(self) -> None:
        names = (
            "grounders",
            "objects",
            "levels",
            "categories",
            "image_size",
            "conditions",
            "grasp_planners",
            "phrasings",
        )
        for name in names:
            object.__setattr__(self, name, tuple(getattr(self, name)))
        object.__setattr__(self, "object_packs", tuple(tuple(pack) for pack in self.object_packs))
        object.__setattr__(self, "grounder_args", tuple(sorted(tuple(arg) for arg in self.grounder_args)))
        if not self.grounders or not all(isinstance(g, str) and g for g in self.grounders):
            raise ValueError(f"grounders must be one or more non-empty names, got {self.grounders!r}")
        _check_unique("grounders", self.grounders)
        if not self.grasp_planners or not all(isinstance(p, str) and p for p in self.grasp_planners):
            raise ValueError(f"grasp_planners must be one or more non-empty names, got {self.grasp_planners!r}")
        _check_unique("grasp_planners", self.grasp_planners)
        # summary.json keys its agents (grounder, or grounder + planner) by label beside these two
        if reserved := sorted(set(self.agents) & {"meta", "comparisons"}):
            raise ValueError(f"grounder names {reserved} are reserved for summary.json's own keys")
        if not self.objects or any(split not in SPLITS for split in self.objects):
            raise ValueError(f"objects must be one or more of {SPLITS}, got {self.objects!r}")
        _check_unique("objects", self.objects)
        if not self.levels or any(level not in LEVELS for level in self.levels):
            raise ValueError(f"levels must be one or more of {LEVELS}, got {self.levels!r}")
        _check_unique("levels", self.levels)
        if not self.categories or any(c not in CATEGORIES for c in self.categories):
            raise ValueError(f"categories must be one or more of {CATEGORIES}, got {self.categories!r}")
        _check_unique("categories", self.categories)
        if not isinstance(self.episodes_per_cell, int) or self.episodes_per_cell < 1:
            raise ValueError(f"episodes_per_cell must be a positive integer, got {self.episodes_per_cell!r}")
        if not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"seed must be a non-negative integer, got {self.seed!r}")
        if self.views not in (1, 5):
            raise ValueError(f"views must be 1 or 5, got {self.views!r}")
        if self.protocol not in PROTOCOLS:
            raise ValueError(f"protocol must be one of {tuple(PROTOCOLS)}, got {self.protocol!r}")
        if len(self.image_size) != 2 or not all(isinstance(v, int) and 32 <= v <= 2048 for v in self.image_size):
            raise ValueError(f"image_size must be (width, height) ints in [32, 2048], got {self.image_size!r}")
        if not self.conditions:
            raise ValueError("conditions must name one or more condition sets (e.g. 'nominal')")
        for label in self.conditions:
            conditions_of(label)  # a ValueError naming the valid conditions and values
        _check_unique("conditions", self.conditions)
        if not all(len(pack) == 2 and all(isinstance(v, str) and v for v in pack) for pack in self.object_packs):
            raise ValueError(f"object_packs must be (folder, content hash) pairs, got {self.object_packs!r}")
        for arg in self.grounder_args:
            if len(arg) != 3 or not all(isinstance(v, str) and v for v in arg) or arg[0] not in self.grounders:
                raise ValueError(f"grounder_args must be (grounder of the run, key, JSON value) triples, got {arg!r}")
            json.loads(arg[2])  # a JSONDecodeError (a ValueError) names a value that is not JSON
        keys = [arg[:2] for arg in self.grounder_args]
        if len(set(keys)) != len(keys):
            raise ValueError(f"grounder_args give one key twice: {sorted(k for k in keys if keys.count(k) > 1)}")
        if not self.phrasings or any(phrasing not in PHRASINGS for phrasing in self.phrasings):
            raise ValueError(f"phrasings must be one or more of {PHRASINGS}, got {self.phrasings!r}")
        _check_unique("phrasings", self.phrasings)
        share = self.absent_share
        if isinstance(share, bool) or not isinstance(share, (int, float)) or not 0.0 <= share <= 1.0:
            raise ValueError(f"absent_share must be a number in [0, 1], got {share!r}")
        if self.position_frame not in POSITION_FRAMES:
            raise ValueError(f"position_frame must be one of {POSITION_FRAMES}, got {self.position_frame!r}")
        if not (self.device in ("cpu", "cuda") or (isinstance(self.device, str) and self.device.startswith("cuda:"))):
            raise ValueError(f"device must be 'cpu', 'cuda' or 'cuda:N', got {self.device!r}")

    @property
    def agents(self) -> tuple[str, ...]:
        """The labels results are reported under, one per (grounder, planner): see ``agent_label``."""
        return tuple(agent_label(g, p, self.grasp_planners) for g in self.grounders for p in self.grasp_planners)

    def to_json(self) -> dict[str, Any]:
        return {
            key: [list(v) if isinstance(v, tuple) else v for v in value] if isinstance(value, tuple) else value
            for key, value in asdict(self).items()
        }

    def grounder_kwargs(self, grounder: str) -> dict[str, Any]:
        """The keyword arguments ``grounder`` is loaded with (``load_grounder(grounder, **...)``), device aside."""
        return {key: json.loads(value) for name, key, value in self.grounder_args if name == grounder}

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> BenchConfig:
        names = {f.name for f in fields(cls)}
        if not isinstance(data, dict):
            raise ValueError(f"a benchmark config must be a JSON object, got {data!r}")
        # Keys added after version 2: a run made before them ran without grounder arguments, on the CPU,
        # with the seen phrasing and no absent targets.
        data = {**{key: value for key, value in ADDED_IN_VERSION_3.items() if key not in data}, **data}
        if set(data) != names:
            missing, extra = sorted(names - set(data)), sorted(set(data) - names)
            raise ValueError(
                f"a benchmark config must have exactly the keys {sorted(names)} (missing {missing}, unknown {extra});"
                " a run folder made by an earlier version of hifics-sim cannot be resumed"
            )
        return cls(**data)


ADDED_IN_VERSION_3: dict[str, Any] = {
    "grounder_args": [],
    "device": "cpu",
    "phrasings": ["seen"],
    "absent_share": 0.0,
    "position_frame": "robot",
}


def config_differences(old: BenchConfig, new: BenchConfig) -> list[str]:
    """One 'key: old -> new' line per setting that differs."""
    a, b = old.to_json(), new.to_json()
    return [f"{key}: {a[key]!r} -> {b[key]!r}" for key in a if a[key] != b[key]]


def agent_label(grounder: str, planner: str, planners: tuple[str, ...]) -> str:
    """How summaries and tables name a grounder run with a grasp planner: the grounder's name when the
    run has one planner (config.json says which), else 'grounder + planner'."""
    return grounder if len(planners) == 1 else f"{grounder} + {planner}"


@dataclass(frozen=True)
class Episode:
    """One episode of a run; ``key`` identifies it in results.jsonl."""

    grounder: str
    split: str
    level: int
    category: str
    index: int
    seed: int
    conditions: str = NOMINAL_LABEL
    planner: str = DEFAULT_PLANNER
    phrasing: str = "seen"
    target: str = "present"  # or "absent": a request for an object that is not in the scene

    @property
    def key(self) -> tuple[str, str, str, str, int, str, int, str, str]:
        return (
            self.grounder, self.planner, self.conditions, self.split, self.level, self.category, self.index,
            self.phrasing, self.target,
        )  # fmt: skip

    def reset_options(self) -> dict[str, Any]:
        """``HiFiCSGraspEnv.reset``'s options for this episode (its seed is ``seed``)."""
        return {
            "level": self.level,
            "target_category": self.category,
            "objects": self.split,
            "conditions": conditions_of(self.conditions),
            "phrasing": self.phrasing,
            "target": self.target,
        }

    @property
    def scene_key(self) -> tuple[int, str, int, str, str]:
        """What decides the episode's scene (``HiFiCSGraspEnv.reset``'s seed and options): every
        grounder and planner gets the same scene for the same key."""
        return (self.seed, self.split, self.level, self.category, self.conditions)


def scene_groups(episodes: Iterable[Episode]) -> list[list[Episode]]:
    """``episodes`` grouped by ``scene_key``, each group in the given order, the groups in the order of
    their first episodes.

    A worker runs a group back to back, so its env builds the scene once for all of them
    (``HiFiCSGraspEnv(reuse_scenes=True)``). ``plan_episodes``' order gives index-major groups: a
    partial run still covers every cell evenly, now with every agent on the same scenes.
    """
    groups: dict[tuple[int, str, int, str, str], list[Episode]] = {}
    for episode in episodes:
        groups.setdefault(episode.scene_key, []).append(episode)
    return list(groups.values())


def record_key(record: dict[str, Any]) -> tuple[str, str, str, str, int, str, int, str, str]:
    """``Episode.key`` of a record (as ``read_results`` gives it: old records' fields filled in)."""
    target = "present" if record["target_present"] else "absent"
    return (
        record["grounder"], record["planner"], record["conditions"], record["split"], record["level"],
        record["category"], record["index"], record["phrasing"], target,
    )  # fmt: skip


def record_agent(record: dict[str, Any], config: BenchConfig) -> str:
    """The label the record is reported under (``agent_label``)."""
    return agent_label(record["grounder"], record["planner"], config.grasp_planners)


def conditions_of(label: str) -> dict[str, str]:
    """``{name: value}`` of a condition-set label ("nominal" is {}); ValueError on an unknown one."""
    from hifics_sim.conditions import Conditions, parse_assignments

    if not isinstance(label, str) or not label:
        raise ValueError(f"a condition set is 'nominal' or NAME=VALUE[,NAME=VALUE...], got {label!r}")
    mapping = {} if label == NOMINAL_LABEL else parse_assignments(label.split(","))
    if Conditions.from_mapping(mapping).label != label:
        raise ValueError(f"condition set {label!r} must be written {Conditions.from_mapping(mapping).label!r}")
    return mapping


def episode_seed(seed: int, level: int, category: str, index: int) -> int:
    """A scene seed in [0, 2**31) from the run seed and the episode's place in the protocol.

    The category enters by its index in ``CATEGORIES`` (not in the run's subset), so a run over a
    few categories replays exactly the episodes of the full protocol.
    """
    sequence = np.random.SeedSequence([seed, level, CATEGORIES.index(category), index])
    return int(sequence.generate_state(1, dtype=np.uint32)[0] & 0x7FFFFFFF)


def plan_episodes(config: BenchConfig) -> list[Episode]:
    """All episodes of a run; per grounder and planner, index-major so a partial run covers every cell evenly.

    The splits share seeds; their scenes differ all the same, as ``scenes.sample_scene`` draws each
    split from a stream of its own. The condition sets share scenes (all but ``clutter``), so each
    one's difference from nominal is paired; so do the phrasings and the absent-target episodes
    (the first ``absent_episodes_per_cell`` indices of a cell), which change only the request.
    """
    absent = absent_episodes_per_cell(config)
    return [
        Episode(
            grounder,
            split,
            level,
            category,
            index,
            episode_seed(config.seed, level, category, index),
            conditions,
            planner,
            phrasing,
            target,
        )
        for grounder in config.grounders
        for planner in config.grasp_planners
        for index in range(config.episodes_per_cell)
        for target in ("present", "absent")[: 2 if index < absent else 1]
        for conditions in config.conditions
        for phrasing in config.phrasings
        for split in config.objects
        for level in config.levels
        for category in config.categories
    ]


def absent_episodes_per_cell(config: BenchConfig) -> int:
    """How many of a cell's scenes also get an absent-target episode: ``absent_share`` of them, rounded up."""
    return math.ceil(config.absent_share * config.episodes_per_cell - 1e-9)


def _suite(*changes: dict[str, str]) -> tuple[str, ...]:
    from hifics_sim.conditions import Conditions

    return tuple(Conditions.from_mapping(change).label for change in changes)


# Named sets of condition sets: the paper's test-set labels (lighting) and the sensor, table, camera and
# clutter perturbations, each alone against nominal on the same scenes.
SUITES: dict[str, tuple[str, ...]] = {
    "robustness": _suite(
        {},
        {"lighting": "dark"},
        {"lighting": "bright"},
        {"depth_noise": "d455"},
        {"background": "random"},
        {"camera_jitter": "uncalibrated"},
        {"clutter": "dense"},
    )
}


def _check_unique(name: str, values: tuple) -> None:
    if len(set(values)) != len(values):
        raise ValueError(f"{name} must not repeat, got {values!r}")
