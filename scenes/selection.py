"""Which catalog variants make up a level-L scene, and which of them is the target."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from assets.object_asset import CATEGORIES, SPLITS, ObjectAsset
from scenes.attributes import SIZE_RATIO, assign_attributes, volume_proxy
from scenes.ladder import minimal_query_attributes

# At levels >= 2 the target shares its name with a distractor this often (when its category has
# a name with several variants), so that the MRQ needs 2-4 attributes as in the paper.
NAME_SHARING_PROBABILITY = 2 / 3
# ... and when it does and the name has variants of one colour, the target has such a colour twin this often.
COLOR_TWIN_PROBABILITY = 1 / 2
_GROUP_DRAWS = 20


def choose_instances(
    catalog: Sequence[ObjectAsset],
    level: int,
    rng: np.random.Generator,
    target_category: str | None = None,
    objects: str = "seen",
) -> tuple[list[ObjectAsset], int]:
    """``level`` distinct variants of each category (grouped by category in ``CATEGORIES`` order)
        and the index of the target among them.

        The target's category is drawn uniformly unless given. Within a category the variants are
        chosen to differ pairwise in name, colour, shape or size (volume ratio >= ``SIZE_RATIO``)
        whenever the catalog allows. At levels >= 2, with probability ``NAME_SHARING_PROBABILITY``
        the distractors share the target's name, as many as its category has variants of that name
    (e.g. a red and a green apple, or three apples at level 3). The target's
        group is drawn so that the target has a unique description without its position whenever the
        catalog allows, so (names being category-specific) ``query_ladder`` cannot fail on it whatever
        the placement.

        ``objects`` is the object split (``assets.SPLITS``) the target comes from. A ``"seen"`` scene
        holds seen objects only, as training data does; in a ``"novel-instance"`` or ``"novel-class"``
        scene the target is of that split and the distractors come from every split.
    """
    if objects not in SPLITS:
        raise ValueError(f"objects must be one of {SPLITS}, got {objects!r}")
    if objects == "seen":
        catalog = [a for a in catalog if a.split == "seen"]
    if isinstance(level, bool) or not isinstance(level, (int, np.integer)) or level < 1:
        raise ValueError(f"level must be an int >= 1, got {level!r}")
    if target_category is not None and target_category not in CATEGORIES:
        raise ValueError(f"target_category must be one of {CATEGORIES} or None, got {target_category!r}")
    pools = {category: _distinct_variants(catalog, category) for category in CATEGORIES}
    short = {category: len(pool) for category, pool in pools.items() if len(pool) < level}
    if short:
        raise ValueError(f"catalog must hold >= {level} variants per category for level {level}, has {short}")
    lacking = [c for c in CATEGORIES if not any(a.split == objects for a in pools[c])]
    if target_category in lacking or (target_category is None and len(lacking) == len(CATEGORIES)):
        raise ValueError(f"the catalog has no {objects!r} object in {target_category or 'any category'}")
    if target_category is None:
        # Uniform over the categories that have a target of this split (all five on the shipped catalog).
        eligible = [c for c in CATEGORIES if c not in lacking]
        target_category = eligible[int(rng.integers(len(eligible)))]

    instances: list[ObjectAsset] = []
    target_index = -1
    for category in CATEGORIES:
        if category == target_category:
            group = _target_group(pools[category], level, rng, objects)
            # The target's slot is random so that placement order carries no hint of it.
            slot = int(rng.integers(level))
            group.insert(slot, group.pop(0))
            target_index = len(instances) + slot
        else:
            group = _pick_distinguishable(pools[category], level, rng, chosen=[])
        instances.extend(group)
    return instances, target_index


def _target_group(pool: list[ObjectAsset], level: int, rng: np.random.Generator, split: str) -> list[ObjectAsset]:
    """The target's category group with the target (of ``split``) first, redrawn (a bounded number
    of times) until the target can be referred to without its position, so that no placement
    leaves it ambiguous."""
    eligible = [a for a in pool if a.split == split]
    shared_names = sorted({a.name for a in eligible if sum(b.name == a.name for b in pool) >= 2})
    share_name = level >= 2 and bool(shared_names) and rng.random() < NAME_SHARING_PROBABILITY
    group: list[ObjectAsset] = []
    for _ in range(_GROUP_DRAWS):
        if share_name:
            # Drawn once, not inside the comprehension (which would draw a name per pool member).
            name = shared_names[int(rng.integers(len(shared_names)))]
            same_name = [a for a in pool if a.name == name]
            # Colour twins (a large and a small red apple) make "the smaller red apple" necessary.
            twins = [a for a in same_name if a.split == split and sum(b.color == a.color for b in same_name) >= 2]
            if twins and rng.random() < COLOR_TWIN_PROBABILITY:
                target = twins[int(rng.integers(len(twins)))]
                same_color = [a for a in same_name if a.color == target.color]
                group = [target, *_pick_distinguishable(same_color, 1, rng, [target])]
            else:
                candidates = [a for a in same_name if a.split == split]
                group = [candidates[int(rng.integers(len(candidates)))]]
            # Every distractor the name allows shares it: among three apples, colour or size alone
            # may not single one out, and "the larger red apple" is needed as in the paper.
            group += _pick_distinguishable(same_name, level - len(group), rng, chosen=group)
            group += _pick_distinguishable(pool, level - len(group), rng, chosen=group)
        else:
            group = [eligible[int(rng.integers(len(eligible)))]]
            group += _pick_distinguishable(pool, level - 1, rng, chosen=group)
        # Coincident positions: assign_attributes gives no instance a position.
        if minimal_query_attributes(assign_attributes(group, np.zeros((level, 2))), 0) is not None:
            break
    return group


def _pick_distinguishable(
    pool: list[ObjectAsset], count: int, rng: np.random.Generator, chosen: list[ObjectAsset]
) -> list[ObjectAsset]:
    """``count`` variants of ``pool`` not in ``chosen``, in random order, preferring ones that are
    distinguishable from ``chosen`` and from each other."""
    taken = {a.variant for a in chosen}
    candidates = [pool[i] for i in rng.permutation(len(pool)) if pool[i].variant not in taken]
    picks: list[ObjectAsset] = []
    for candidate in candidates:
        if len(picks) < count and all(_distinguishable(candidate, other) for other in chosen + picks):
            picks.append(candidate)
    for candidate in candidates:
        if len(picks) < count and all(candidate.variant != p.variant for p in picks):
            picks.append(candidate)
    return picks


def _distinguishable(a: ObjectAsset, b: ObjectAsset) -> bool:
    if (a.name, a.color, a.shape) != (b.name, b.color, b.shape):
        return True
    volume_a, volume_b = volume_proxy(a), volume_proxy(b)
    return max(volume_a, volume_b) >= SIZE_RATIO * min(volume_a, volume_b)


def _distinct_variants(catalog: Sequence[ObjectAsset], category: str) -> list[ObjectAsset]:
    by_variant = {a.variant: a for a in catalog if a.category == category}
    return [by_variant[variant] for variant in sorted(by_variant)]
