"""Absent-target queries: on synthetic scenes (no physics), each one refers to no object of the scene."""

from __future__ import annotations

from collections import Counter

import pytest
from test_ladder import synthetic_scene

import assets
from scenes.absent import ABSENT_KINDS, absent_query
from scenes.language import PHRASINGS, frame_of


@pytest.fixture(scope="module")
def catalog():
    return assets.catalog()


def referents(scene, noun):
    return [o for o in scene.objects if noun in o.asset.nouns or noun in o.asset.category_nouns]


@pytest.mark.parametrize("phrasing", PHRASINGS)
def test_absent_queries_refer_to_nothing(catalog, phrasing):
    kinds = Counter()
    for seed in range(200):
        scene, _ = synthetic_scene(catalog, 1 + seed % 3, seed)
        query = absent_query(scene, catalog, phrasing)
        assert frame_of(query.text) is not None and query.count == len(query.attributes)
        assert not any(all(o.attributes.get(k) == v for k, v in query.attributes.items()) for o in scene.objects)
        kind = next((k for k in ("color", "size") if k in query.attributes), "name")
        kinds[kind] += 1
        noun = next(n for o in catalog if o.name == query.attributes["name"] for n in o.nouns if n in query.text)
        modifiers = {k: v for k, v in query.attributes.items() if k != "name"}
        # No object the noun may name has the modifier (a name query: the noun names no object at all).
        assert not [o for o in referents(scene, noun) if all(o.attributes.get(k) == v for k, v in modifiers.items())]
        assert absent_query(scene, catalog, phrasing) == query  # deterministic
    assert set(kinds) == set(ABSENT_KINDS), kinds
    with pytest.raises(ValueError, match="phrasing"):
        absent_query(scene, catalog, "poetic")
