"""``sample_scene``: choose the objects of a level, lay them out, settle them, and build the ladder."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

import numpy as np

from assets.object_asset import CATEGORIES, SPLITS, ObjectAsset
from scenes.attributes import assign_attributes
from scenes.ladder import AmbiguousTargetError, query_ladder
from scenes.placement import CLUTTER_LAYOUTS, LayoutError, sample_layout, yaw_quaternion
from scenes.scene import Scene, SceneObject
from scenes.selection import choose_instances

LEVELS = (1, 2, 3)
MAX_ATTEMPTS = 25
MIN_TARGET_VISIBLE = 0.5  # the target at least half unoccluded, so that its visible part identifies it
MIN_OBJECT_VISIBLE = 0.25  # every object clearly visible, so distractors are real distractors
# The target whole in the picture, not cut by the image border (0.998: a target that merely touches
# the border in the low-resolution check). At 0.95, 11 of 180 targets touched it, all tall bottles and
# cans at the workspace's near edge whose tops lean out of the frame (0.954-0.991 in frame): a pump
# bottle's head, unseen, met the palm, and oracle-mask grasps failed on them.
MIN_TARGET_IN_FRAME = 0.998


class SettledLayoutLike(Protocol):
    positions: np.ndarray
    quaternions: np.ndarray
    visible_fraction: np.ndarray
    stable: bool


class SceneWorld(Protocol):
    """What scene sampling needs from a physics world (``hifics_sim.world.TabletopWorld``)."""

    assets: list[ObjectAsset]

    @property
    def workspace(self) -> tuple[tuple[float, float], tuple[float, float]]: ...

    def settle_layout(
        self, assets: Sequence[ObjectAsset], xy: np.ndarray, quaternions: np.ndarray
    ) -> SettledLayoutLike: ...

    def in_frame_fraction(self, index: int) -> float: ...


class SceneSamplingError(RuntimeError):
    """No valid scene was found for a seed within ``MAX_ATTEMPTS`` draws."""


def _check_args(level: object, seed: object, target_category: object, objects: object, clutter: object) -> None:
    if isinstance(level, bool) or not isinstance(level, (int, np.integer)) or int(level) not in LEVELS:
        raise ValueError(f"level must be one of {LEVELS}, got {level!r}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or int(seed) < 0:
        raise ValueError(f"seed must be a non-negative int, got {seed!r}")
    if target_category is not None and target_category not in CATEGORIES:
        raise ValueError(f"target_category must be one of {CATEGORIES} or None, got {target_category!r}")
    if objects not in SPLITS:
        raise ValueError(f"objects must be one of {SPLITS}, got {objects!r}")
    if clutter not in CLUTTER_LAYOUTS:
        raise ValueError(f"clutter must be one of {tuple(CLUTTER_LAYOUTS)}, got {clutter!r}")


def _clutter_area(
    workspace: tuple[tuple[float, float], tuple[float, float]], area: float
) -> tuple[tuple[float, float], tuple[float, float]]:
    """The central ``area`` fraction (per side) of the workspace rectangle.

    Written as a margin so that ``area=1`` returns the workspace's own floats (version 1's layouts).
    """
    margins = [0.5 * (1.0 - area) * (high - low) for low, high in workspace]
    return tuple((low + margin, high - margin) for (low, high), margin in zip(workspace, margins, strict=True))


def sample_scene(
    level: int,
    seed: int,
    target_category: str | None = None,
    objects: str = "seen",
    *,
    world: SceneWorld,
    clutter: str = "default",
) -> Scene:
    """A settled level-``level`` scene for ``seed``: ``level`` instances of each category.

    ``objects`` is the target's object split (``assets.SPLITS``): a ``"seen"`` scene holds seen
    objects only; a novel one has a target of that split and distractors from every split
    (``scenes.choose_instances``). Deterministic: the same (level, seed, target_category,
    objects) gives the same scene in the same ``world`` (``hifics_sim.world.TabletopWorld``, or
    anything with its ``SceneWorld`` methods: scenes itself has no simulator). Layouts that do
    not settle, leave the target less than half visible from ``observe`` or cut by the image
    border (less than ``MIN_TARGET_IN_FRAME`` of it in the frame), or admit no unique
    referring query are redrawn from the same seeded stream. ``clutter`` (``CLUTTER_LAYOUTS``)
    sets the placement area and the gaps between objects; every clutter draws from the same
    stream, so the same seed picks the same objects first and packs them differently. On return
    ``world`` holds the settled scene.

    Args:
        level: 1, 2 or 3: instances per category.
        seed: the scene's seed.
        target_category: the target's category, or None to draw it.
        objects: the target's object split.
        world: the simulator the scene is settled in.
        clutter: a ``CLUTTER_LAYOUTS`` name.

    Returns:
        The scene: its objects, their attributes and poses, the target and its query ladder.

    Raises:
        ValueError: an argument is out of range (the message names it).
        SceneSamplingError: no valid scene within ``MAX_ATTEMPTS`` draws.
    """
    _check_args(level, seed, target_category, objects, clutter)
    category_code = -1 if target_category is None else CATEGORIES.index(target_category)
    # Seen scenes keep version 1's stream; each novel split gets a stream of its own.
    split_code = [] if objects == "seen" else [SPLITS.index(objects)]
    rng = np.random.default_rng([int(seed), int(level), category_code + 1, *split_code])
    layout_spec = CLUTTER_LAYOUTS[clutter]
    x_range, y_range = _clutter_area(world.workspace, layout_spec.area)
    for _ in range(MAX_ATTEMPTS):
        instances, target = choose_instances(world.assets, int(level), rng, target_category, objects)
        try:
            footprints = sample_layout(instances, rng, x_range, y_range, layout_spec.gaps)
        except LayoutError:
            continue
        xy = np.array([[f.x, f.y] for f in footprints])
        quaternions = np.array([yaw_quaternion(f.yaw) for f in footprints])
        layout = world.settle_layout(instances, xy, quaternions)
        visible = layout.visible_fraction
        if not layout.stable or visible[target] < MIN_TARGET_VISIBLE or visible.min() < MIN_OBJECT_VISIBLE:
            continue
        if world.in_frame_fraction(target) < MIN_TARGET_IN_FRAME:
            continue
        attributes = assign_attributes(instances, layout.positions[:, :2])
        objects = [
            SceneObject(asset=asset, position=tuple(p), quaternion=tuple(q), attributes=attrs)
            for asset, p, q, attrs in zip(instances, layout.positions, layout.quaternions, attributes, strict=True)
        ]
        scene = Scene(objects=objects, target=target, level=int(level), seed=int(seed))
        try:
            scene.ladder = query_ladder(scene)
        except AmbiguousTargetError:
            continue
        return scene
    raise SceneSamplingError(f"no valid level-{level} scene for seed {seed} after {MAX_ATTEMPTS} attempts")
