"""``EpisodeRecord``: one line of a run's results.jsonl, typed.

The worker makes one from the env's final info (``from_info``) or from a failure (``error``); every
reader (runner, summary, tables, report, compare) gets them from ``read_results``, which builds them
with ``from_json``: each field is checked there (type and range, so a hand-edited line cannot crash a
report or give an Ov-SA of a million), and what records of earlier versions lack is filled in there,
once.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, fields
from typing import Any

from grasping.planners import DEFAULT_PLANNER
from hifics_sim.bench.plan import NOMINAL_LABEL, Episode
from hifics_sim.bench.text import one_line

ERROR_FAILURE = "error"  # the failure reason of an episode that did not finish


@dataclass(frozen=True)
class EpisodeRecord:
    """One episode's outcome, as results.jsonl holds it (one JSON object a line, ``to_json``).

    An absent-target episode (``target_present`` False) holds SA = GA = 0 so that every reader's
    arithmetic works; summaries leave it out of SA and GA and score it by ``no_target_correct`` and
    ``false_grasp``. A failed one (``error`` set, ``failure`` "error") scores SA = GA = 0 and names its
    kind in ``error_type``: the exception's class name, or "timeout", "worker_died", "stopped".
    """

    grounder: str
    split: str
    level: int
    category: str
    index: int
    seed: int
    sa: float
    ga: float
    iou: list = field(default_factory=list)  # per round; per round and view with several views
    queries: list[dict[str, Any]] = field(default_factory=list)  # asked: text, count, attributes
    timings: dict[str, float] = field(default_factory=dict)
    error: str | None = None
    error_type: str | None = None
    failure: str | None = None
    # Filled in for records of earlier versions, which ran the nominal conditions, the default planner,
    # the seen phrasing and a present target.
    planner: str = DEFAULT_PLANNER
    conditions: str = NOMINAL_LABEL
    phrasing: str = "seen"
    target_present: bool = True
    views: int = 1
    target_name: str | None = None
    target_variant: str | None = None
    minimal_count: int | None = None
    correct_round: int | list | None = None
    grasp_detail: str = ""
    position_frame: str | None = None
    no_target_correct: bool | None = None
    false_grasp: bool | None = None
    deterministic: bool | None = None  # a grounder's first episode only: its first round predicted twice

    @classmethod
    def from_info(
        cls,
        episode: Episode,
        views: int,
        info: dict[str, Any],
        failure: str | None,
        timings: dict[str, float],
        deterministic: bool | None = None,
    ) -> EpisodeRecord:
        """The record of a finished episode from the env's final ``info``; ``failure`` is the agent's
        account of it (``RGSAgent.failure``), ``deterministic`` the rollout's check where it made one."""
        present = bool(info["target_present"])
        return cls(
            **_episode_fields(episode, views),
            target_name=info["target_name"],
            target_variant=info["target_variant"],
            queries=info["queries"],
            minimal_count=info["minimal_count"],
            iou=info["iou"],
            correct_round=info["correct_round"],
            # an absent target has no SA or GA (the env's are None)
            sa=info["sa"] if present else 0.0,
            ga=info["ga"] if present else 0.0,
            failure=failure,
            grasp_detail=info["grasp_detail"],
            timings=timings,
            position_frame=info["position_frame"],
            no_target_correct=info["no_target_correct"],
            false_grasp=info["false_grasp"],
            deterministic=deterministic,
        )

    @classmethod
    def error_record(cls, episode: Episode, views: int, message: str, error_type: str) -> EpisodeRecord:
        """The record of an episode that did not finish: SA = GA = 0, the reason on one line in ``error``."""
        return cls(
            **_episode_fields(episode, views),
            sa=0.0,
            ga=0.0,
            failure=ERROR_FAILURE,
            error=one_line(message),
            error_type=error_type,
        )

    @classmethod
    def from_json(cls, data: Any) -> EpisodeRecord:
        """A record from a parsed results.jsonl line.

        Raises:
            ValueError: ``data`` is no episode record: what is wrong (the first field found wrong).
        """
        if not isinstance(data, dict):
            raise ValueError(f"it is a JSON {type(data).__name__}, not an object")
        missing = [key for key in _REQUIRED if key not in data]
        if missing:
            raise ValueError(f"it lacks the fields {missing}")
        for key, (check, expected) in _CHECKS.items():
            if key in data and not check(data[key]):
                raise ValueError(f"field {key!r} is {_shown(data[key])}, not {expected}")
        known = {f.name for f in fields(cls)}
        record = cls(**{key: value for key, value in data.items() if key in known})
        if isinstance(record.conditions, dict):  # records of the conditions' first form
            record = cls(**{**asdict(record), "conditions": json.dumps(record.conditions, sort_keys=True)})
        return record

    def to_json(self) -> dict[str, Any]:
        """The results.jsonl object (``deterministic`` only where it was checked). Its lists and dicts are the
        record's own, not copies: ``read_results`` makes one per line, and a deep copy tripled its time."""
        data = {name: getattr(self, name) for name in _FIELD_NAMES}
        if data["deterministic"] is None:
            del data["deterministic"]
        return data

    @property
    def key(self) -> tuple[str, str, str, str, int, str, int, str, str]:
        """Which episode of a run this is (``plan.Episode.key``)."""
        return (
            self.grounder, self.planner, self.conditions, self.split, self.level, self.category, self.index,
            self.phrasing, "present" if self.target_present else "absent",
        )  # fmt: skip


_FIELD_NAMES = tuple(f.name for f in fields(EpisodeRecord))


def _episode_fields(episode: Episode, views: int) -> dict[str, Any]:
    return {
        "grounder": episode.grounder,
        "planner": episode.planner,
        "conditions": episode.conditions,
        "split": episode.split,
        "level": episode.level,
        "category": episode.category,
        "index": episode.index,
        "seed": episode.seed,
        "views": views,
        "phrasing": episode.phrasing,
        "target_present": episode.target == "present",
    }


# -- the checks of from_json ---------------------------------------------------------------------


def _number(value: Any, low: float, high: float) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and low <= value <= high


def _integer(value: Any, low: int) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and value >= low


def _optional(check: Callable[[Any], bool]) -> Callable[[Any], bool]:
    return lambda value: value is None or check(value)


def _text(value: Any) -> bool:
    return isinstance(value, str)


def _flag(value: Any) -> bool:
    return isinstance(value, bool)


def _an_iou(value: Any) -> bool:
    # one view: a float per round; several views: a list of floats per round
    return _number(value, 0.0, 1.0) or (isinstance(value, list) and all(_number(v, 0.0, 1.0) for v in value))


def _a_query(value: Any) -> bool:
    return (
        isinstance(value, dict)
        and isinstance(value.get("text"), str)
        and _integer(value.get("count"), 0)
        and isinstance(value.get("attributes"), dict)
    )


_REQUIRED = ("grounder", "split", "level", "category", "index", "seed", "sa", "ga", "error", "failure")
_REQUIRED += ("iou", "queries", "timings")
# Each field's check and how a message states what it must be; a field a record may lack is checked
# when it is there.
_CHECKS: dict[str, tuple[Callable[[Any], bool], str]] = {
    "grounder": (lambda v: _text(v) and v != "", "a non-empty string"),
    "split": (_text, "a string"),
    "level": (lambda v: _integer(v, 1), "an integer >= 1"),
    "category": (_text, "a string"),
    "index": (lambda v: _integer(v, 0), "an integer >= 0"),
    "seed": (lambda v: _integer(v, 0), "an integer >= 0"),
    "sa": (lambda v: _number(v, 0.0, 100.0), "a number in [0, 100]"),
    "ga": (lambda v: _number(v, 0.0, 100.0), "a number in [0, 100]"),
    "error": (_optional(_text), "a string or null"),
    "failure": (_optional(_text), "a string or null"),
    "iou": (lambda v: isinstance(v, list) and all(map(_an_iou, v)), "a list of IoUs in [0, 1] (a list per round)"),
    "queries": (
        lambda v: isinstance(v, list) and all(map(_a_query, v)),
        "a list of {text: string, count: integer >= 0, attributes: object}",
    ),
    "timings": (
        lambda v: isinstance(v, dict) and all(_number(t, 0.0, math.inf) for t in v.values()),
        "an object of durations in seconds (numbers >= 0)",
    ),
    "planner": (_text, "a string"),
    "conditions": (lambda v: isinstance(v, str | dict), "a string"),
    "phrasing": (_text, "a string"),
    "views": (lambda v: _integer(v, 1), "an integer >= 1"),
    "target_present": (_flag, "true or false"),
    "error_type": (_optional(_text), "a string or null"),
    "target_name": (_optional(_text), "a string or null"),
    "target_variant": (_optional(_text), "a string or null"),
    "minimal_count": (_optional(lambda v: _integer(v, 0)), "an integer >= 0 or null"),
    "correct_round": (_optional(lambda v: _integer(v, 0) or isinstance(v, list)), "an integer, a list or null"),
    "grasp_detail": (_text, "a string"),
    "position_frame": (_optional(_text), "a string or null"),
    "no_target_correct": (_optional(_flag), "true, false or null"),
    "false_grasp": (_optional(_flag), "true, false or null"),
    "deterministic": (_flag, "true or false"),
}


def _shown(value: Any) -> str:
    text = json.dumps(value)
    return text if len(text) <= 80 else text[:77] + "..."
