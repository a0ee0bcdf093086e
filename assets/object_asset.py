"""The record that describes one object variant of the catalog."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

CATEGORIES: tuple[str, ...] = ("fruit", "soda can", "food container", "spray bottle", "hardware")
# Open-vocabulary splits (OCID-VLG's idea): training data holds "seen" objects only; a novel
# instance is an unseen variant of a seen name, a novel class a name no seen object uses.
SPLITS: tuple[str, ...] = ("seen", "novel-instance", "novel-class")


@dataclass(frozen=True)
class VisualPart:
    """One visual mesh of an object (multi-part objects have several).

    ``rgba`` is the part's dominant colour; a part with a ``texture`` (a PNG mapped by the mesh's
    texture coordinates: a printed label, a fruit's skin) shows the texture's colours instead.
    ``specular`` and ``shininess`` (MuJoCo material, 0-1) set how glossy it looks.
    """

    mesh: Path
    rgba: tuple[float, float, float, float]
    texture: Path | None = None
    specular: float = 0.5
    shininess: float = 0.5


@dataclass(frozen=True)
class ObjectAsset:
    """One object variant.

    Mesh frame convention: +z up, the object's resting face at z = 0, centred in x/y, so a body
    placed at the table-top height rests on the table.
    """

    variant: str  # unique id, e.g. "apple_red_large"; also the folder name of its meshes
    name: str  # what a person calls it, e.g. "apple", "coke can"
    category: str  # one of CATEGORIES
    color: str  # a colour word as it appears in a query, e.g. "red"
    shape: str  # "round", "cylindrical", "rectangular", ...
    size_cm: tuple[float, float, float]  # x, y, z extents of the visual mesh
    mass_kg: float
    friction: float  # sliding friction coefficient
    nouns: tuple[str, ...]  # ways a query may name it; nouns[0] == name
    category_nouns: tuple[str, ...]  # ways a query may name its category; [0] is the canonical noun
    visual_parts: tuple[VisualPart, ...]
    collision_meshes: tuple[Path, ...]  # convex parts
    upright: bool = True  # rests on its base (a banana or a lying charger may be False)
    split: str = "seen"  # one of SPLITS
