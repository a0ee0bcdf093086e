"""Rendering attribute sets as referring queries in the paper's styles.

A query reads "<template with> the [size] [color] [shape] NOUN [position phrase]", e.g.
"Can you grab the smaller red apple on the left?" (the paper's examples put colour before shape:
"the larger blue circular food container"). The template and the noun synonym are chosen once
per ladder (a ``Phrasing``), so the steps of a ladder differ only by the attributes they add.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from scenes.attributes import NOUN_KEYS

TEMPLATES: tuple[str, ...] = (
    "Grasp the {}.",
    "Can you grab the {}?",
    "Please pass me the {}.",
    "Where is the {}?",
    "Give me the {}.",
    "Pick the {}.",
    "Pick up the {}.",
    "Grab the {}.",
    "Please grab the {}.",
    "Could you hand me the {}?",
    "Fetch the {}.",
    "I need the {}.",
)
POSITION_PHRASES: dict[str, str] = {
    "left": "on the left",
    "right": "on the right",
    "middle": "in the middle",
    "front": "in the front",
    "back": "in the back",
}
PREMODIFIER_KEYS: tuple[str, ...] = ("size", "color", "shape")  # word order before the noun


@dataclass(frozen=True)
class Phrasing:
    """The template (with one ``{}`` for the noun phrase) and the noun a query is rendered with."""

    template: str
    noun: str


def choose_phrasing(nouns: Sequence[str], rng: np.random.Generator) -> Phrasing:
    """A template and one of ``nouns`` (the asset's synonyms for the query's noun), drawn from ``rng``."""
    if not nouns or not all(isinstance(n, str) and n for n in nouns):
        raise ValueError(f"nouns must be a non-empty sequence of non-empty strings, got {nouns!r}")
    template = TEMPLATES[int(rng.integers(len(TEMPLATES)))]
    return Phrasing(template=template, noun=nouns[int(rng.integers(len(nouns)))])


def render_query(attributes: Mapping[str, str], phrasing: Phrasing) -> str:
    """The query text for ``attributes`` (one noun key plus modifiers), e.g. "Grab the red apple on the left."."""
    nouns = [key for key in NOUN_KEYS if key in attributes]
    if len(nouns) != 1:
        raise ValueError(f"attributes must hold exactly one of {NOUN_KEYS}, got keys {sorted(attributes)}")
    unknown = set(attributes) - set(NOUN_KEYS) - set(PREMODIFIER_KEYS) - {"position"}
    if unknown:
        raise ValueError(f"attributes holds unknown keys {sorted(unknown)}")
    words = [attributes[key] for key in PREMODIFIER_KEYS if key in attributes]
    words.append(phrasing.noun)
    if "position" in attributes:
        position = attributes["position"]
        if position not in POSITION_PHRASES:
            raise ValueError(f"attributes['position'] must be one of {sorted(POSITION_PHRASES)}, got {position!r}")
        words.append(POSITION_PHRASES[position])
    return phrasing.template.format(" ".join(words))
