"""Requests for an object that is not in the scene: the correct answer is an empty mask.

An absent-target query is made from the scene's target by changing one thing a person could say
about it so that it matches nothing (``ABSENT_KINDS``):

- ``color``: the target's name with a colour no object of that name has ("the blue apple");
- ``size``: the target's name with the size class no object of that name has (only for a target
  that has a size: "the larger apple" when both apples are the smaller ones of the fruit);
- ``name``: a catalog name no object of the scene has, of any split ("the mango").

"Matches nothing" is judged on the words, not only on the attribute values: the query's noun may
refer to every object that has it among its nouns or its category's nouns ("sprayer" names every
spray bottle), and none of those may have the query's modifier. The kind is drawn uniformly among
those the scene allows, then the query among that kind's candidates, from the scene's seed.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from assets.object_asset import ObjectAsset
from scenes.language import MASS_NOUNS, PHRASINGS, choose_phrasing, render_query
from scenes.scene import Query, Scene, SceneObject

ABSENT_KINDS: tuple[str, ...] = ("color", "size", "name")
_ABSENT_STREAMS = {"seen": 0xAB5E, "novel": 0xAB5F}
_OTHER_SIZE = {"smaller": "larger", "larger": "smaller"}


def absent_query(scene: Scene, catalog: Sequence[ObjectAsset], phrasing: str = "seen") -> Query:
    """A query for an object that is not in ``scene`` (module docstring), worded in the
    ``phrasing`` vocabulary; names and colours come from ``catalog`` (the scene's object catalog).

    Raises:
        ValueError: an unknown ``phrasing``, or no candidate at all (a catalog without another
            name or colour).
    """
    if phrasing not in PHRASINGS:
        raise ValueError(f"phrasing must be one of {PHRASINGS}, got {phrasing!r}")
    candidates = absent_candidates(scene, catalog)
    kinds = [kind for kind in ABSENT_KINDS if candidates[kind]]
    if not kinds:
        raise ValueError(f"the scene with seed {scene.seed} admits no absent-target query from this catalog")
    rng = np.random.default_rng([scene.seed, _ABSENT_STREAMS[phrasing]])
    pool = candidates[kinds[int(rng.integers(len(kinds)))]]
    attributes, noun = pool[int(rng.integers(len(pool)))]
    modifiers = {key: value for key, value in attributes.items() if key != "name"}
    wording = choose_phrasing((noun,), rng, values=modifiers, phrasing=phrasing)
    return Query(text=render_query(attributes, wording), attributes=attributes, count=len(attributes))


def absent_candidates(scene: Scene, catalog: Sequence[ObjectAsset]) -> dict[str, list[tuple[dict[str, str], str]]]:
    """Per kind, every (attributes, noun) that refers to no object of ``scene``, in a fixed order."""
    target = scene.objects[scene.target]
    own = target.attributes
    colors = sorted({asset.color for asset in catalog})
    found: dict[str, list[tuple[dict[str, str], str]]] = {kind: [] for kind in ABSENT_KINDS}
    for noun in target.asset.nouns:
        referents = _referents(scene.objects, noun)
        for color in colors:
            if not any(obj.attributes["color"] == color for obj in referents):
                found["color"].append(({"name": own["name"], "color": color}, noun))
        other_size = _OTHER_SIZE.get(own.get("size"))
        # A size word on a mass noun reads oddly ("the larger jam"): its countable nouns carry it.
        if (
            other_size
            and noun not in MASS_NOUNS
            and not any(obj.attributes.get("size") == other_size for obj in referents)
        ):
            found["size"].append(({"name": own["name"], "size": other_size}, noun))
    present_names = {obj.attributes["name"] for obj in scene.objects}
    by_name = {asset.name: asset for asset in sorted(catalog, key=lambda a: a.variant)}
    for name in sorted(set(by_name) - present_names):
        for noun in by_name[name].nouns:
            if not _referents(scene.objects, noun):
                found["name"].append(({"name": name}, noun))
    return found


def _referents(objects: Sequence[SceneObject], noun: str) -> list[SceneObject]:
    """The objects a query's ``noun`` may refer to: those with it among their nouns or their category's."""
    return [obj for obj in objects if noun in obj.asset.nouns or noun in obj.asset.category_nouns]
