"""The options of one ``HiFiCSGraspEnv.reset``, checked in one place, and the env's own settings that
share their rules."""

from __future__ import annotations

from collections.abc import Collection, Mapping
from dataclasses import dataclass
from typing import Any

from assets import CATEGORIES, SPLITS
from hifics_sim.conditions import Conditions
from hifics_sim.requests import TARGETS
from scenes import LEVELS
from scenes.language import PHRASINGS

# The keys reset(options=...) reads.
RESET_OPTIONS = ("level", "target_category", "objects", "conditions", "phrasing", "target")


def check_choice(name: str, value: Any, allowed: Collection[Any]) -> None:
    """ValueError naming ``name``, its value and the allowed ones unless ``value`` is one of them."""
    if value not in allowed:
        raise ValueError(f"{name} must be one of {tuple(allowed)}, got {value!r}")


@dataclass(frozen=True)
class ResetOptions:
    """One episode's options: the env's settings with ``reset(options=...)`` applied.

    ``target_category`` None lets the seed choose the target's category; ``target`` "absent" asks for
    an object that is not in the scene (its right answer: an empty mask).
    """

    level: int
    objects: str
    conditions: Conditions
    phrasing: str
    target_category: str | None = None
    target: str = "present"

    def updated(self, options: Mapping[str, Any] | None) -> ResetOptions:
        """These options with ``options`` (``reset``'s argument) applied.

        Raises:
            TypeError: ``options`` is not a dict.
            ValueError: an unknown key or value (the message names it).
        """
        if options is not None and not isinstance(options, Mapping):
            raise TypeError(
                f"reset options must be a dict (or None), got {type(options).__name__}; "
                f"accepted keys: {', '.join(map(repr, RESET_OPTIONS))}"
            )
        options = dict(options or {})
        unknown = set(options) - set(RESET_OPTIONS)
        if unknown:
            raise ValueError(f"unknown reset options {sorted(unknown)}; known: {', '.join(map(repr, RESET_OPTIONS))}")
        chosen = ResetOptions(
            level=options.get("level", self.level),
            objects=options.get("objects", self.objects),
            conditions=self.conditions.updated(options.get("conditions")),
            phrasing=options.get("phrasing", self.phrasing),
            target_category=options.get("target_category"),
            target=options.get("target", "present"),
        )
        chosen.check("options[{!r}]")
        return chosen

    def check(self, name: str = "{}") -> None:
        """ValueError for a value out of range; ``name`` formats each field's name in the message."""
        check_choice(name.format("level"), self.level, LEVELS)
        if self.target_category is not None:
            check_choice(name.format("target_category"), self.target_category, CATEGORIES)
        check_choice(name.format("objects"), self.objects, SPLITS)
        check_choice(name.format("phrasing"), self.phrasing, PHRASINGS)
        check_choice(name.format("target"), self.target, TARGETS)

    def scene_key(self, seed: int) -> tuple:
        """What of these options decides the scene and its images: the words (phrasing, target) do not."""
        return (seed, self.level, self.target_category, self.objects, self.conditions)
