"""Rendering attribute sets as referring queries in the ways people phrase requests.

A query is a request frame ("Can you grab the {}?", "I'm looking for the {}.") around a noun
phrase. The noun phrase takes one of three shapes (``NOUN_PHRASE_STYLES``):

- ``prenominal``: "the [size] [colour] [shape] NOUN [position]", the paper's order ("the larger
  blue circular food container");
- ``relative``: colour, shape and position in a relative clause, "the smaller apple that is red
  and on the left";
- ``appositive``: "the red one, the apple" (only in frames that end with the noun phrase).

Frames, styles and the words for each attribute value come in two vocabularies (``PHRASINGS``):
``seen`` (what training exports are written in) and ``novel`` (frames, styles and synonyms that
never occur in an exported training or validation query), so a test can tell a model that reads a
request from one that learned its sentence frames. A novel query draws from the novel frames and,
where a value has novel words, from those.

Everything is chosen once per ladder (a ``Phrasing``), so the steps of a ladder differ only by the
attributes they add.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from scenes.attributes import NOUN_KEYS

PHRASINGS: tuple[str, ...] = ("seen", "novel")
# Each frame holds "the {}" once: the noun phrase fills the braces.
FRAMES: dict[str, tuple[str, ...]] = {
    "seen": (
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
        "Can you pick up the {}?",
        "Could you please grab the {}?",
        "Would you pass me the {}?",
        "Hand me the {}, please.",
        "Please pick up the {}.",
        "Take the {}.",
        "Get the {}.",
        "Bring me the {}.",
        "I want the {}.",
        "I would like the {}.",
        "Can I have the {}?",
        "Could you get me the {}?",
        "Please fetch the {}.",
        "Lift the {}.",
        "Pick up the {} for me.",
        "Grab the {} for me, please.",
        "Can you find the {}?",
        "Which one is the {}?",
        "Show me the {}.",
        "Go get the {}.",
        "Would you mind grabbing the {}?",
        "I'd like you to pick up the {}.",
        "Please hand me the {}.",
        "Could you pick up the {}, please?",
        "Get me the {}, please.",
        "The {}, please.",
        "Can you reach the {}?",
        "Pass the {} to me.",
        "Please take the {}.",
        "Grab hold of the {}.",
    ),
    "novel": (
        "Would you be so kind as to hand me the {}?",
        "I'm looking for the {}.",
        "Mind passing me the {}?",
        "Do you see the {}? Pick it up.",
        "Robot, grab the {}.",
        "Could I get the {}?",
        "Pick out the {}.",
        "Retrieve the {}.",
        "Go ahead and grab the {}.",
        "Help me out and fetch the {}.",
        "I could use the {}.",
        "Snag the {}.",
        "Let me have the {}.",
        "Quick, pass me the {}!",
    ),
}
# The appositive is novel: a novel query may take any style, a seen one never the appositive.
NOUN_PHRASE_STYLES: dict[str, tuple[str, ...]] = {
    "seen": ("prenominal", "relative"),
    "novel": ("prenominal", "relative", "appositive"),
}
# The words a query may use for each attribute value, per vocabulary; a value missing from a
# vocabulary is said as itself ("red"). The novel ones never occur in a seen query.
VALUE_WORDS: dict[str, dict[str, dict[str, tuple[str, ...]]]] = {
    "seen": {
        "color": {"gray": ("gray", "grey"), "silver": ("silver", "silvery")},
        "size": {"smaller": ("smaller", "small"), "larger": ("larger", "bigger", "big")},
        "shape": {
            "round": ("round", "circular"),
            "cylindrical": ("cylindrical", "cylinder-shaped"),
            "rectangular": ("rectangular", "box-shaped"),
            "pear-shaped": ("pear-shaped", "teardrop-shaped"),
        },
        "position": {
            "left": ("on the left", "on the left side", "to the left of the others"),
            "right": ("on the right", "on the right side", "to the right of the others"),
            "middle": ("in the middle", "in the center"),
            "front": ("in the front", "at the front", "closest to the robot"),
            "back": ("in the back", "at the back", "farthest from the robot"),
        },
    },
    "novel": {
        "color": {
            "gray": ("ash-gray",),
            "red": ("scarlet",),
            "purple": ("violet",),
            "silver": ("metallic",),
            "black": ("jet-black",),
            "white": ("snow-white",),
            "blue": ("bluish",),
            "green": ("greenish",),
            "yellow": ("yellowish",),
            "orange": ("orangey",),
            "pink": ("pinkish",),
            "brown": ("brownish",),
        },
        "size": {"smaller": ("tinier", "more compact"), "larger": ("bulkier", "heftier")},
        "shape": {
            "round": ("ball-shaped",),
            "cylindrical": ("tube-shaped",),
            "rectangular": ("boxy",),
            "oval": ("egg-shaped",),
            "long": ("elongated",),
            "curved": ("crescent-shaped",),
            "square": ("squarish",),
            "pear-shaped": ("bulb-shaped",),
        },
        "position": {
            "left": ("furthest to the left", "over on the left"),
            "right": ("furthest to the right", "over on the right"),
            "middle": ("between the others",),
            "front": ("nearest the robot", "at the near end"),
            "back": ("furthest from the robot", "at the far end"),
        },
    },
}
POSITION_VALUES: tuple[str, ...] = ("left", "right", "middle", "front", "back")
PREMODIFIER_KEYS: tuple[str, ...] = ("size", "color", "shape")  # word order before the noun
CLAUSE_KEYS: tuple[str, ...] = ("color", "shape", "position")  # what a relative clause says ("that is red and round")
# Nouns a size word reads oddly on ("the larger jam"): a ladder that says a size names the object
# by one of its countable nouns ("the larger jam jar") when it has one.
MASS_NOUNS = frozenset(
    {
        "jam", "spice", "yogurt", "yoghurt", "juice", "milk", "chocolate milk", "glue", "tape", "duct tape",
        "painter's tape", "hairspray", "hair spray", "perfume", "sanitizer", "room spray", "iced tea",
        "root beer", "takeout", "spray", "hardware",
    }
)  # fmt: skip


@dataclass(frozen=True)
class Phrasing:
    """How a ladder's queries are worded: the frame (one ``{}`` for the noun phrase, after "the"),
    the noun, the noun phrase's style and the word chosen for each (attribute, value); a value
    without a chosen word is said as itself."""

    template: str
    noun: str
    style: str = "prenominal"
    words: Mapping[tuple[str, str], str] = field(default_factory=dict)


def value_words(key: str, value: str, phrasing: str = "seen") -> tuple[str, ...]:
    """The words a ``phrasing`` query may use for attribute ``key`` = ``value`` (novel: its novel
    words where it has some, else the seen ones)."""
    if phrasing not in PHRASINGS:
        raise ValueError(f"phrasing must be one of {PHRASINGS}, got {phrasing!r}")
    if key == "position" and value not in POSITION_VALUES:
        raise ValueError(f"a position must be one of {POSITION_VALUES}, got {value!r}")
    words = VALUE_WORDS[phrasing][key].get(value)
    if words is None and phrasing == "novel":
        return value_words(key, value, "seen")
    return words or (value,)


def choose_phrasing(
    nouns: Sequence[str],
    rng: np.random.Generator,
    values: Mapping[str, str] | None = None,
    phrasing: str = "seen",
) -> Phrasing:
    """A frame, style, one of ``nouns`` (the asset's synonyms for the query's noun) and a word for
    each modifier in ``values`` (the target's attributes the ladder may say), drawn from ``rng``
    in the ``phrasing`` vocabulary.

    A ladder that says a size avoids mass nouns, and a colour or shape word that repeats a word of
    the noun ("the orange orange", "the pear-shaped pear") is replaced by another word for the
    value, or (a colour with no other word) said as "orange-colored".
    """
    if phrasing not in PHRASINGS:
        raise ValueError(f"phrasing must be one of {PHRASINGS}, got {phrasing!r}")
    if not nouns or not all(isinstance(n, str) and n for n in nouns):
        raise ValueError(f"nouns must be a non-empty sequence of non-empty strings, got {nouns!r}")
    values = dict(values or {})
    frames = FRAMES[phrasing]
    template = frames[int(rng.integers(len(frames)))]
    styles = [s for s in NOUN_PHRASE_STYLES[phrasing] if s != "appositive" or _ends_with_phrase(template)]
    # A novel frame that does not end with the noun phrase keeps the seen styles' word order.
    styles = styles or list(NOUN_PHRASE_STYLES["seen"])
    style = styles[int(rng.integers(len(styles)))]
    countable = [n for n in nouns if n not in MASS_NOUNS] if "size" in values else []
    pool = countable or list(nouns)
    noun = pool[int(rng.integers(len(pool)))]
    words: dict[tuple[str, str], str] = {}
    for key in ("color", "size", "position", "shape"):
        if key not in values:
            continue
        candidates = value_words(key, values[key], phrasing)
        if key in ("color", "shape"):
            candidates = tuple(w for w in candidates if not _shares_word(w, noun)) or (
                f"{candidates[0]}-colored" if key == "color" else candidates[0],
            )
        words[(key, values[key])] = candidates[int(rng.integers(len(candidates)))]
    return Phrasing(template=template, noun=noun, style=style, words=words)


def render_query(attributes: Mapping[str, str], phrasing: Phrasing) -> str:
    """The query text for ``attributes`` (one noun key plus modifiers), e.g. "Grab the red apple on the left."."""
    nouns = [key for key in NOUN_KEYS if key in attributes]
    if len(nouns) != 1:
        raise ValueError(f"attributes must hold exactly one of {NOUN_KEYS}, got keys {sorted(attributes)}")
    unknown = set(attributes) - set(NOUN_KEYS) - set(PREMODIFIER_KEYS) - {"position"}
    if unknown:
        raise ValueError(f"attributes holds unknown keys {sorted(unknown)}")
    if "position" in attributes and attributes["position"] not in POSITION_VALUES:
        raise ValueError(f"attributes['position'] must be one of {POSITION_VALUES}, got {attributes['position']!r}")
    said = {
        key: phrasing.words.get((key, value), value_words(key, value)[0])
        for key, value in attributes.items()
        if key not in NOUN_KEYS
    }
    return phrasing.template.format(_noun_phrase(said, phrasing))


def frame_of(text: str) -> str | None:
    """The frame (of either vocabulary) ``text`` was written in; the longest one when several fit
    ("Pick up the {} for me." before "Pick up the {}."), None when none does."""
    fitting = [frame for frame in _ALL_FRAMES if _FRAME_PATTERNS[frame].fullmatch(text)]
    return max(fitting, key=len) if fitting else None


def _noun_phrase(said: Mapping[str, str], phrasing: Phrasing) -> str:
    position = [said["position"]] if "position" in said else []
    clause = [said[key] for key in CLAUSE_KEYS if key in said]
    if phrasing.style == "relative" and clause:
        before = [said["size"]] if "size" in said else []
        predicate = clause[0] if len(clause) == 1 else ", ".join(clause[:-1]) + " and " + clause[-1]
        return " ".join([*before, phrasing.noun, "that is", predicate])
    premodifiers = [said[key] for key in PREMODIFIER_KEYS if key in said]
    if phrasing.style == "appositive" and (premodifiers or position):
        return " ".join([*premodifiers, "one", *position]) + f", the {phrasing.noun}"
    return " ".join([*premodifiers, phrasing.noun, *position])


def _ends_with_phrase(template: str) -> bool:
    return template.rstrip(".?!").endswith("{}")


def _shares_word(word: str, noun: str) -> bool:
    return bool(set(re.split(r"[\s-]+", word)) & set(re.split(r"[\s-]+", noun)))


_ALL_FRAMES = tuple(frame for split in PHRASINGS for frame in FRAMES[split])
_FRAME_PATTERNS = {frame: re.compile(re.escape(frame).replace(r"\{\}", ".+")) for frame in _ALL_FRAMES}
