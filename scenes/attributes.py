"""The attribute model: what a person can say about each object of a scene.

Every object gets the intrinsic attributes of its asset:

- ``category``: the canonical category noun (``asset.category``, e.g. "soda can");
- ``name``: what a person calls it (``asset.name``, e.g. "coke can");
- ``color``: ``asset.color``; ``shape``: ``asset.shape``.

and, where meaningful, two relative attributes, each relative to the other instances of the
same category only (the paper's distractors). Both split the instances into classes at clear
gaps, so a value can be shared: with three apples, two can be "smaller" or "on the left", and
"the smaller red apple" is then the shortest unique description, as in the paper.

- ``size``: the volume proxy is the product of the asset's ``size_cm`` extents. With two or
  more instances sorted by volume, the split is the largest ratio between neighbours; if it is
  at least ``SIZE_RATIO``, the instances below it are "smaller" and those above it "larger".
  Otherwise no instance has a size.
- ``position``: in the robot's frame as a person standing behind the robot sees it (+y is
  left, larger x is back). With two or more instances sorted by y, every gap of at least
  ``SEPARATION_M`` between neighbours splits them into lateral groups: the leftmost group is
  "left", the rightmost "right", any group between them "middle". With no such gap, the same
  is done along x: the front-most group is "front" (smallest x), the back-most "back", and
  groups between them get none. With no gap along either axis no instance has a position.
  A single instance has neither size nor position.

  That is the ``robot`` frame (``POSITION_FRAMES``). In the ``camera`` frame the same rules run
  on ``camera_frame_xy``: left and right along a view's image rows, front and back along its
  columns (front at the image bottom), both as laid on the table, so the words differ by view.

Every value but "middle" names one side of a split, so it also holds relative to any subset of
the category that contains the object (e.g. the two apples among three fruit): each instance
with another value lies on the other side. ``scenes.ladder`` relies on that.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from assets.object_asset import ObjectAsset

SIZE_RATIO = 1.3  # a size difference a person notices at a glance
SEPARATION_M = 0.10  # centre offset, more than an object's width (<= 7.6 cm across), for "left of" / "in front of"
NOUN_KEYS: tuple[str, ...] = ("name", "category")  # a query names the object by exactly one of these
MODIFIER_KEYS: tuple[str, ...] = ("color", "size", "position", "shape")
# Relative values that name no side of a split, so need not hold within a subset (module docstring).
NON_EXTREME_VALUES = frozenset({"middle"})
POSITION_FRAMES: tuple[str, ...] = ("robot", "camera")  # whose left and front position words name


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


def camera_frame_xy(positions_xy: np.ndarray, camera_pose: np.ndarray) -> np.ndarray:
    """World x/y positions (N, 2) re-expressed for a view (``camera_pose``: world-from-camera, OpenCV
    axes) so that ``assign_attributes``' rules name the image's sides: the new y grows toward
    image-left and the new x toward image-top, each the camera's axis laid flat on the table.
    The top view's camera looks straight down with image-left at +y, so its frame is the robot's."""
    rotation = np.asarray(camera_pose, dtype=np.float64)[:3, :3]
    axes = []
    for axis in (-rotation[:, 1], -rotation[:, 0]):  # image-up, image-left
        flat = axis[:2]
        if np.linalg.norm(flat) < 1e-6:
            raise ValueError(f"camera_pose's image axes must not be vertical, got rotation {rotation.tolist()}")
        axes.append(flat / np.linalg.norm(flat))
    return np.asarray(positions_xy, dtype=np.float64) @ np.column_stack(axes)


def volume_proxy(asset: ObjectAsset) -> float:
    """The product of the asset's extents, cm^3: what "smaller" and "larger" compare."""
    return float(np.prod(asset.size_cm))


def _relative_sizes(volumes: np.ndarray) -> list[str | None]:
    order = np.argsort(volumes, kind="stable")
    ratios = volumes[order[1:]] / volumes[order[:-1]]
    split = int(np.argmax(ratios))
    if ratios[split] < SIZE_RATIO:
        return [None] * len(volumes)
    sizes: list[str | None] = ["larger"] * len(volumes)
    for index in order[: split + 1]:
        sizes[index] = "smaller"
    return sizes


def _groups_along(values: np.ndarray) -> list[list[int]]:
    """Indices grouped by ascending ``values``, split wherever neighbours are ``SEPARATION_M`` apart."""
    order = np.argsort(values, kind="stable")
    groups = [[int(order[0])]]
    for previous, index in zip(order[:-1], order[1:], strict=True):
        if values[index] - values[previous] >= SEPARATION_M:
            groups.append([])
        groups[-1].append(int(index))
    return groups


def _relative_positions(xy: np.ndarray) -> list[str | None]:
    positions: list[str | None] = [None] * len(xy)
    # Ascending -y: the leftmost group first, as seen from behind the robot.
    lateral, depth = _groups_along(-xy[:, 1]), _groups_along(xy[:, 0])
    if len(lateral) > 1:
        groups, names = lateral, ["left", *["middle"] * (len(lateral) - 2), "right"]
    elif len(depth) > 1:
        groups, names = depth, ["front", *[None] * (len(depth) - 2), "back"]
    else:
        return positions
    for group, name in zip(groups, names, strict=True):
        for index in group:
            positions[index] = name
    return positions
