"""The minimal referring query (MRQ) of a target and the ladder of richer queries that follows it.

A query's attribute set S maps attribute names to values: exactly one noun key (``name`` or
``category``) plus any of the modifiers ``color``, ``size``, ``position``, ``shape``. An object
matches S if it has every key of S with the same value (an object lacking a key does not
match); S is unique if the target is its only match among all objects of the scene.

The MRQ is found by full-brevity search: attribute sets of the target's own values by
increasing size A = |S| (the noun counts as one). Among sets of equal size the first in this
fixed preference order wins:

1. the noun: ``name`` before ``category`` (people name objects: "the apple", not "the fruit");
2. the modifiers, compared as the sorted tuple of their ranks in ``MODIFIER_PREFERENCE``
   (colour, size, position, shape: most to least salient in a top view), lowest first.

A modifier is usable with a noun only if its value holds relative to the objects the noun
refers to. Relative values are computed among all same-category instances; every value but
"middle" names one side of a split of the category and so holds within any subset, while "the
apple in the middle" would mislead when only two of three fruit are apples. So "middle" is used only
with a noun that refers to every instance of the target's category.

The ladder starts with the MRQ; each next query keeps its noun and adds the next usable
modifier of the target not yet in it, in preference order, at most ``MAX_ADDITIONS`` times
(SA's 100/75/50/25 steps). Supersets of a unique set are unique, so every step is unique.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from itertools import combinations

import numpy as np

from scenes.attributes import MODIFIER_KEYS, NON_EXTREME_VALUES, NOUN_KEYS, assign_attributes, camera_frame_xy
from scenes.language import PHRASINGS, choose_phrasing, render_query
from scenes.scene import Query, Scene

NOUN_PREFERENCE: tuple[str, ...] = ("name", "category")
MODIFIER_PREFERENCE: tuple[str, ...] = ("color", "size", "position", "shape")
MAX_ADDITIONS = 3
# Mixed into the scene seed so that the text draws are independent of the sampler's draws; the
# novel phrasing draws from a stream of its own.
_TEXT_STREAMS = {"seen": 0x7E47, "novel": 0x7E48}


class AmbiguousTargetError(ValueError):
    """No attribute set identifies the target uniquely (e.g. two identical objects side by side).

    The scene sampler catches it and resamples.
    """


def minimal_query_attributes(attrs: Sequence[Mapping[str, str]], target: int) -> dict[str, str] | None:
    """The MRQ's attribute set for ``attrs[target]`` (see the module docstring), or None if none is unique."""
    _check_attributes(attrs, target)
    usable = {noun: _usable_modifiers(attrs, target, noun) for noun in NOUN_PREFERENCE}
    for modifier_count in range(len(MODIFIER_PREFERENCE) + 1):
        for noun in NOUN_PREFERENCE:
            # combinations() of a preference-ordered list yields the rank tuples in ascending order.
            for modifiers in combinations(usable[noun], modifier_count):
                query = {key: attrs[target][key] for key in (noun, *modifiers)}
                if _is_unique(query, attrs, target):
                    return query
    return None


def query_ladder(scene: Scene, seed: int | None = None, phrasing: str = "seen") -> list[Query]:
    """The MRQ of ``scene.target`` and up to ``MAX_ADDITIONS`` richer queries; text drawn from ``seed``
    (default ``scene.seed``) in the ``phrasing`` vocabulary (``scenes.language.PHRASINGS``).
    Raises ``AmbiguousTargetError`` if the target has no unique query."""
    if phrasing not in PHRASINGS:
        raise ValueError(f"phrasing must be one of {PHRASINGS}, got {phrasing!r}")
    attrs = [obj.attributes for obj in scene.objects]
    minimal = minimal_query_attributes(attrs, scene.target)
    if minimal is None:
        raise AmbiguousTargetError(
            f"target {scene.target} ({scene.objects[scene.target].asset.variant}) of the scene with seed "
            f"{scene.seed} has no unique attribute set: {attrs[scene.target]}"
        )
    noun = next(key for key in NOUN_PREFERENCE if key in minimal)
    additions = [key for key in _usable_modifiers(attrs, scene.target, noun) if key not in minimal]
    steps = [minimal]
    for key in additions[:MAX_ADDITIONS]:
        steps.append({**steps[-1], key: attrs[scene.target][key]})

    asset = scene.objects[scene.target].asset
    text_seed = scene.seed if seed is None else seed
    if text_seed < 0:
        raise ValueError(f"seed must be a non-negative int, got {text_seed}")
    rng = np.random.default_rng([text_seed, _TEXT_STREAMS[phrasing]])
    nouns = asset.nouns if noun == "name" else asset.category_nouns
    wording = choose_phrasing(nouns, rng, values={k: v for k, v in steps[-1].items() if k != noun}, phrasing=phrasing)
    return [Query(text=render_query(step, wording), attributes=step, count=len(step)) for step in steps]


def camera_frame_ladder(scene: Scene, camera_pose: np.ndarray, phrasing: str = "seen") -> list[Query]:
    """``query_ladder`` with position words in one view's image (``scenes.attributes.camera_frame_xy``):
    the objects' positions are reassigned in that frame, so the ladder is minimal for the view."""
    assets = [obj.asset for obj in scene.objects]
    xy = camera_frame_xy(np.array([obj.position[:2] for obj in scene.objects]), camera_pose)
    objects = [
        dataclasses.replace(obj, attributes=attrs)
        for obj, attrs in zip(scene.objects, assign_attributes(assets, xy), strict=True)
    ]
    return query_ladder(dataclasses.replace(scene, objects=objects, ladder=None), phrasing=phrasing)


def _usable_modifiers(attrs: Sequence[Mapping[str, str]], target: int, noun: str) -> list[str]:
    own = attrs[target]
    same_category = [a for a in attrs if a["category"] == own["category"]]
    noun_covers_category = all(a[noun] == own[noun] for a in same_category)
    return [
        key
        for key in MODIFIER_PREFERENCE
        if key in own and (noun_covers_category or own[key] not in NON_EXTREME_VALUES)
    ]


def _is_unique(query: Mapping[str, str], attrs: Sequence[Mapping[str, str]], target: int) -> bool:
    matches = [i for i, a in enumerate(attrs) if all(a.get(key) == value for key, value in query.items())]
    return matches == [target]


def _check_attributes(attrs: Sequence[Mapping[str, str]], target: int) -> None:
    if not 0 <= target < len(attrs):
        raise ValueError(f"target must index attrs (0..{len(attrs) - 1}), got {target}")
    known = set(NOUN_KEYS) | set(MODIFIER_KEYS)
    for index, values in enumerate(attrs):
        missing = [key for key in NOUN_KEYS if key not in values]
        unknown = set(values) - known
        if missing or unknown:
            raise ValueError(
                f"attrs[{index}] must hold {NOUN_KEYS} and only keys of {sorted(known)}; "
                f"missing {missing}, unknown {sorted(unknown)}"
            )
