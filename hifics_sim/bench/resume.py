"""``hifics-bench --resume``: the command-line settings that continue a run as it was started.

A run's ``config.json`` pins what its episodes are (``BenchConfig``); ``execution.json`` keeps the
settings of how it ran that a user expects a resume to keep (the per-episode timeout, the error limit,
what is recorded). ``--resume`` alone takes both as its defaults; an option given again on the command
line replaces its default, so the original command plus ``--resume`` parses to the same settings.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from hifics_sim.bench.errors import BenchError
from hifics_sim.bench.plan import SUITES, BenchConfig, conditions_of
from hifics_sim.bench.results import CONFIG_FILE, EXECUTION_FILE

# Execution field -> the hifics-bench option (its argparse dest) that a resume keeps.
RESUMED_EXECUTION = {
    "timeout_s": "timeout",
    "max_errors": "max_errors",
    "video": "video",
    "save_episodes": "save_episodes",
    "grounder_server": "grounder_server",
    "batch_size": "batch_size",
}
_SERVER_CHOICE = {True: "on", False: "off", None: "auto"}


def execution_settings(execution: Any) -> dict[str, Any]:
    """What ``execution.json`` holds: the ``RESUMED_EXECUTION`` fields of an ``Execution``."""
    return {field: getattr(execution, field) for field in RESUMED_EXECUTION}


def resume_arguments(parser: argparse.ArgumentParser, argv: Sequence[str], out: Path) -> argparse.Namespace:
    """``argv`` parsed with the run in ``out`` as the defaults (``out`` holds a config.json).

    An option that collects its values (``--grounder-arg``, ``--object-pack``) and is given in ``argv``
    replaces the run's values instead of adding to them.

    Raises:
        BenchError: config.json or execution.json cannot be read.
    """
    given = parser.parse_args(argv)
    defaults = defaults_from_run(out)
    collecting = {
        action.dest for action in parser._actions if isinstance(action, argparse._AppendAction | argparse._ExtendAction)
    }
    defaults = {
        dest: value for dest, value in defaults.items() if dest not in collecting or getattr(given, dest) is None
    }
    parser.set_defaults(**defaults)
    return parser.parse_args(argv)


def defaults_from_run(out: Path) -> dict[str, Any]:
    """The command-line defaults that reproduce the run in ``out``: its config.json, and its
    execution.json where the run wrote one (runs of earlier versions did not)."""
    return {**_config_defaults(out / CONFIG_FILE), **_execution_defaults(out / EXECUTION_FILE)}


def _config_defaults(config_path: Path) -> dict[str, Any]:
    try:
        config = BenchConfig.from_json(json.loads(config_path.read_text()))
    except (ValueError, TypeError) as error:
        raise BenchError(f"{config_path} is not a benchmark config: {error}") from error
    suite = next((name for name, labels in SUITES.items() if labels == config.conditions), None)
    if suite is None and len(config.conditions) != 1:
        raise BenchError(f"{config_path}: condition sets {list(config.conditions)} are neither one set nor a suite")
    return {
        "protocol": config.protocol,
        "grounders": list(config.grounders),
        "grasp_planners": list(config.grasp_planners),
        "objects": list(config.objects),
        "phrasings": list(config.phrasings),
        "absent_share": config.absent_share,
        "position_frame": config.position_frame,
        "levels": list(config.levels),
        "categories": list(config.categories),
        "episodes_per_cell": config.episodes_per_cell,
        "seed": config.seed,
        "views": config.views,
        "image_size": list(config.image_size),
        "suite": suite,
        # None for a suite or nominal: --conditions and --suite exclude each other
        "conditions": None
        if suite is not None
        else [f"{k}={v}" for k, v in conditions_of(config.conditions[0]).items()] or None,
        "object_packs": [folder for folder, _ in config.object_packs],
        "grounder_args": [tuple(arg) for arg in config.grounder_args],
        "device": config.device,
    }


def _execution_defaults(path: Path) -> dict[str, Any]:
    if not path.is_file():
        return {}
    try:
        saved = json.loads(path.read_text())
        if not isinstance(saved, dict):
            raise TypeError(f"it holds a JSON {type(saved).__name__}, not an object")
    except (ValueError, TypeError) as error:
        raise BenchError(f"{path} is not a run's execution settings: {error}") from error
    defaults = {RESUMED_EXECUTION[field]: value for field, value in saved.items() if field in RESUMED_EXECUTION}
    if "grounder_server" in defaults:
        defaults["grounder_server"] = _SERVER_CHOICE.get(defaults["grounder_server"], "auto")
    return defaults
