"""The attribute model: what a person can say about each object of a scene.

Every object gets the intrinsic attributes of its asset:

- ``category``: the canonical category noun (``asset.category``, e.g. "soda can");
- ``name``: what a person calls it (``asset.name``, e.g. "coke can");
- ``color``: ``asset.color``; ``shape``: ``asset.shape``.

and, where meaningful, two relative attributes, each relative to the other instances of the
same category only (the paper's distractors):

- ``size``: the volume proxy is the product of the asset's ``size_cm`` extents. With two or
  more instances, an object is "smaller" if every other instance is at least
  ``SIZE_RATIO`` times its volume, "larger" if it is at least ``SIZE_RATIO`` times every other
  instance's volume; otherwise it has no size.
- ``position``: in the robot's frame as a person standing behind the robot sees it (+y is
  left, larger x is back). With two or more instances: if every pair is at least
  ``SEPARATION_M`` apart in y, the instances are ordered laterally, the extremes are "left"
  and "right", and with exactly three the one between them is "middle". Otherwise, if every
  pair is at least ``SEPARATION_M`` apart in x, the extremes are "front" (smallest x) and
  "back" (largest x) and any instance between them gets none. Otherwise no instance has a
  position. A single instance has neither size nor position.

All relative values but "middle" describe an extreme of the category, so they also hold
relative to any subset of it that contains the object (e.g. the two apples among three fruit);
``scenes.ladder`` relies on that.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from assets.object_asset import ObjectAsset

SIZE_RATIO = 1.3  # a size difference a person notices at a glance
SEPARATION_M = 0.06  # centre offset that makes "left of" / "in front of" unambiguous
NOUN_KEYS: tuple[str, ...] = ("name", "category")  # a query names the object by exactly one of these
MODIFIER_KEYS: tuple[str, ...] = ("color", "size", "position", "shape")
# Relative values that do not describe an extreme of the category (see the module docstring).
NON_EXTREME_VALUES = frozenset({"middle"})


def assign_attributes(assets: Sequence[ObjectAsset], positions_xy: np.ndarray) -> list[dict[str, str]]:
    """The attribute values of each object, given the objects' world x/y positions (N, 2) in metres."""
    positions = np.asarray(positions_xy, dtype=np.float64)
    if positions.shape != (len(assets), 2) or not np.all(np.isfinite(positions)):
        raise ValueError(f"positions_xy must be finite with shape ({len(assets)}, 2), got shape {positions.shape}")
    attributes = [{"category": a.category, "name": a.name, "color": a.color, "shape": a.shape} for a in assets]
    categories = sorted({a.category for a in assets})
    for category in categories:
        members = [i for i, a in enumerate(assets) if a.category == category]
        if len(members) < 2:
            continue
        volumes = np.array([volume_proxy(assets[i]) for i in members])
        for index, size in zip(members, _relative_sizes(volumes), strict=True):
            if size is not None:
                attributes[index]["size"] = size
        for index, position in zip(members, _relative_positions(positions[members]), strict=True):
            if position is not None:
                attributes[index]["position"] = position
    return attributes


def volume_proxy(asset: ObjectAsset) -> float:
    """The product of the asset's extents, cm^3: what "smaller" and "larger" compare."""
    return float(np.prod(asset.size_cm))


def _relative_sizes(volumes: np.ndarray) -> list[str | None]:
    sizes: list[str | None] = []
    for i, volume in enumerate(volumes):
        others = np.delete(volumes, i)
        if np.all(others >= SIZE_RATIO * volume):
            sizes.append("smaller")
        elif np.all(volume >= SIZE_RATIO * others):
            sizes.append("larger")
        else:
            sizes.append(None)
    return sizes


def _relative_positions(xy: np.ndarray) -> list[str | None]:
    count = len(xy)
    positions: list[str | None] = [None] * count
    if _all_pairs_apart(xy[:, 1]):
        # Descending y: leftmost first as seen from behind the robot.
        order = np.argsort(-xy[:, 1])
        positions[order[0]], positions[order[-1]] = "left", "right"
        if count == 3:
            positions[order[1]] = "middle"
    elif _all_pairs_apart(xy[:, 0]):
        order = np.argsort(xy[:, 0])
        positions[order[0]], positions[order[-1]] = "front", "back"
    return positions


def _all_pairs_apart(values: np.ndarray) -> bool:
    gaps = np.abs(values[:, None] - values[None, :])
    return bool(np.all(gaps[~np.eye(len(values), dtype=bool)] >= SEPARATION_M))
