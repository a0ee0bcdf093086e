"""The attribute model, instance selection and the MRQ ladder, checked on synthetic scenes (no physics).

Scenes take their variants from the real catalog via ``choose_instances`` and random x/y positions in
the workspace. The brute-force checker below is written independently of ``scenes.ladder``: it
enumerates every subset of the target's attributes and tests uniqueness against all objects directly.
"""

from __future__ import annotations

from collections import Counter
from itertools import combinations, pairwise

import numpy as np
import pytest

import assets
from assets.object_asset import CATEGORIES
from scenes.attributes import assign_attributes, camera_frame_xy
from scenes.ladder import AmbiguousTargetError, minimal_query_attributes, query_ladder
from scenes.language import (
    FRAMES,
    PHRASINGS,
    VALUE_WORDS,
    Phrasing,
    choose_phrasing,
    frame_of,
    render_query,
    value_words,
)
from scenes.scene import Scene, SceneObject
from scenes.selection import choose_instances

SEEDS = range(500)
LEVELS = (1, 2, 3)
WORKSPACE_X = (0.26, 0.71)
WORKSPACE_Y = (-0.30, 0.30)
NOUNS = ("name", "category")
MODIFIER_RANK = {"color": 0, "size": 1, "position": 2, "shape": 3}


@pytest.fixture(scope="module")
def catalog():
    return assets.catalog()


def synthetic_scene(catalog, level: int, seed: int) -> tuple[Scene, np.ndarray]:
    rng = np.random.default_rng(seed)
    instances, target = choose_instances(catalog, level, rng)
    xy = np.column_stack([rng.uniform(*WORKSPACE_X, len(instances)), rng.uniform(*WORKSPACE_Y, len(instances))])
    attributes = assign_attributes(instances, xy)
    objects = [
        SceneObject(a, (x, y, 0.0), (1.0, 0.0, 0.0, 0.0), d)
        for a, (x, y), d in zip(instances, xy, attributes, strict=True)
    ]
    return Scene(objects=objects, target=target, level=level, seed=seed), xy


# --- the independent checker -------------------------------------------------------------------


def matches(query: dict[str, str], attrs: dict[str, str]) -> bool:
    return all(key in attrs and attrs[key] == value for key, value in query.items())


def is_unique(query: dict[str, str], all_attrs: list[dict[str, str]], target: int) -> bool:
    return [i for i, attrs in enumerate(all_attrs) if matches(query, attrs)] == [target]


def is_truthful(query: dict[str, str], all_attrs: list[dict[str, str]], target: int) -> bool:
    """'middle' is only said with a noun that names every instance of the target's category."""
    if query.get("position") != "middle":
        return True
    noun = "name" if "name" in query else "category"
    category = all_attrs[target]["category"]
    return all(a[noun] == query[noun] for a in all_attrs if a["category"] == category)


def referring_sets(all_attrs: list[dict[str, str]], target: int) -> list[dict[str, str]]:
    """Every unique, truthful subset of the target's attributes with exactly one noun."""
    items = sorted(all_attrs[target].items())
    found = []
    for size in range(1, len(items) + 1):
        for subset in combinations(items, size):
            query = dict(subset)
            if sum(noun in query for noun in NOUNS) != 1:
                continue
            if is_truthful(query, all_attrs, target) and is_unique(query, all_attrs, target):
                found.append(query)
    return found


def preference_key(query: dict[str, str]) -> tuple:
    noun_rank = 0 if "name" in query else 1
    return len(query), noun_rank, tuple(sorted(MODIFIER_RANK[k] for k in query if k not in NOUNS))


def check_ladder(scene: Scene, phrasing: str = "seen") -> list | None:
    """Assert every documented property of the scene's ladder; None when the target is ambiguous."""
    all_attrs = [obj.attributes for obj in scene.objects]
    target_attrs = all_attrs[scene.target]
    candidates = referring_sets(all_attrs, scene.target)
    try:
        ladder = query_ladder(scene, phrasing=phrasing)
    except AmbiguousTargetError:
        assert candidates == [], f"ladder raised but {candidates[0]} is unique"
        return None
    assert candidates, "ladder returned although no subset is unique"
    first = ladder[0].attributes
    assert is_unique(first, all_attrs, scene.target)
    assert min(len(c) for c in candidates) == len(first), "a smaller unique subset exists"
    assert first == min(candidates, key=preference_key), "tie not broken by the documented preference"

    noun = "name" if "name" in first else "category"
    remaining = [k for k in target_attrs if k not in first and k not in NOUNS]
    usable = [k for k in remaining if is_truthful({**first, k: target_attrs[k]}, all_attrs, scene.target)]
    assert len(ladder) == 1 + min(3, len(usable))
    for previous, step in pairwise(ladder):
        added = set(step.attributes) - set(previous.attributes)
        assert len(added) == 1 and set(previous.attributes) < set(step.attributes)
        assert noun in step.attributes
    asset = scene.objects[scene.target].asset
    nouns = asset.nouns if noun == "name" else asset.category_nouns
    assert len({step.text for step in ladder}) == len(ladder), "two steps read the same"
    assert frame_of(ladder[0].text) in FRAMES[phrasing]
    for step in ladder:
        assert step.count == len(step.attributes)
        assert all(target_attrs[k] == v for k, v in step.attributes.items())
        assert is_unique(step.attributes, all_attrs, scene.target)
        assert is_truthful(step.attributes, all_attrs, scene.target)
        assert any(n in step.text for n in nouns)
        for key, value in step.attributes.items():
            if key not in NOUNS:
                said = value_words(key, value, phrasing)
                assert any(word in step.text for word in said), f"{key}={value!r} missing from {step.text!r}"
    return ladder


LATERAL_RANK = {"left": 0, "middle": 1, "right": 2}
DEPTH_RANK = {"front": 0, "back": 2}
SEPARATION = 0.10
RATIO = 1.3


def split_between(values: np.ndarray, a: float, b: float, gap: float) -> bool:
    """Is there a gap of at least ``gap`` between sorted neighbours of ``values`` lying between a and b?"""
    inside = np.sort(values[(values >= min(a, b)) & (values <= max(a, b))])
    return bool(np.any(np.diff(inside) >= gap))


def check_attribute_truth(scene: Scene, xy: np.ndarray) -> None:
    """Every relative value says something true about the raw positions and sizes, and classes are
    split exactly at the clear gaps (the documented semantics, checked pair by pair)."""
    for obj in scene.objects:
        for key in ("category", "name", "color", "shape"):
            assert obj.attributes[key] == getattr(obj.asset, key)
        if sum(o.asset.category == obj.asset.category for o in scene.objects) == 1:
            assert "position" not in obj.attributes and "size" not in obj.attributes
    for category in {o.asset.category for o in scene.objects}:
        members = [i for i, o in enumerate(scene.objects) if o.asset.category == category]
        if len(members) < 2:
            continue
        attrs = [scene.objects[i].attributes for i in members]
        y, x = xy[members, 1], xy[members, 0]
        volume = np.array([np.prod(scene.objects[i].asset.size_cm) for i in members])
        lateral_split = split_between(y, y.min(), y.max(), SEPARATION)
        depth_split = split_between(x, x.min(), x.max(), SEPARATION)
        positions = [a.get("position") for a in attrs]
        if lateral_split:
            assert all(p in LATERAL_RANK for p in positions), positions
            axis, rank, sign = y, LATERAL_RANK, -1.0  # left = larger y
        elif depth_split:
            assert all(p in DEPTH_RANK or p is None for p in positions), positions
            axis, rank, sign = x, DEPTH_RANK, 1.0
        else:
            assert positions == [None] * len(members), positions
            axis = None
        for a, b in combinations(range(len(members)), 2):
            if axis is not None:
                pa, pb = positions[a], positions[b]
                separated = split_between(axis, axis[a], axis[b], SEPARATION)
                if pa == pb:
                    assert not separated, (pa, axis[a], axis[b])
                elif pa is not None and pb is not None:
                    # The one ranked first (left / front) lies a clear gap before the other.
                    first, second = (a, b) if rank[pa] < rank[pb] else (b, a)
                    assert sign * (axis[second] - axis[first]) >= SEPARATION, (positions, axis)
            sa, sb = attrs[a].get("size"), attrs[b].get("size")
            assert (sa is None) == (sb is None)
            if sa is not None and sa != sb:
                small, large = (a, b) if sa == "smaller" else (b, a)
                assert volume[large] >= RATIO * volume[small], (sa, sb, volume)
        ratios = np.sort(volume)[1:] / np.sort(volume)[:-1]
        if ratios.max() >= RATIO:
            sizes = [a.get("size") for a in attrs]
            assert set(sizes) == {"smaller", "larger"}
            # the split is at the largest ratio between neighbours
            threshold = np.sort(volume)[int(np.argmax(ratios))]
            assert all((s == "smaller") == (v <= threshold) for s, v in zip(sizes, volume, strict=True))
        else:
            assert all("size" not in a for a in attrs)


def ladder_or_none(scene: Scene):
    try:
        return query_ladder(scene)
    except AmbiguousTargetError:
        return None


# --- tests ------------------------------------------------------------------------------------


@pytest.mark.parametrize("level", LEVELS)
@pytest.mark.parametrize("phrasing", PHRASINGS)
def test_ladder_minimal_unique_and_stepwise(catalog, level, phrasing):
    counts, lengths, ambiguous = Counter(), Counter(), 0
    for seed in SEEDS:
        scene, xy = synthetic_scene(catalog, level, seed)
        check_attribute_truth(scene, xy)
        ladder = check_ladder(scene, phrasing)
        if ladder is None:
            ambiguous += 1
            continue
        counts[ladder[0].count] += 1
        lengths[len(ladder)] += 1
    print(
        f"\nlevel {level}: {len(SEEDS)} seeds, ladder[0].count {dict(sorted(counts.items()))}, "
        f"ladder length {dict(sorted(lengths.items()))}, ambiguous {ambiguous}"
    )
    assert ambiguous == 0, "choose_instances should make the target referable without its position"
    if level == 1:
        assert set(counts) == {1}
    else:
        assert sum(n for count, n in counts.items() if count >= 2) >= 0.5 * len(SEEDS)
    if level == 3:
        # "the larger red apple": shared colour and shared size class need both (measured: 42 of 500 on
        # the 26-object catalog, 16 of 500 on the 101-object one, whose seen names have more variants apart)
        assert counts[3] >= 0.025 * len(SEEDS)


@pytest.mark.parametrize("level", LEVELS)
def test_choose_instances_composition(catalog, level):
    shared, target_categories = 0, Counter()
    for seed in range(200):
        instances, target = choose_instances(catalog, level, np.random.default_rng(seed))
        per_category = Counter(a.category for a in instances)
        assert per_category == Counter({c: level for c in CATEGORIES})
        assert len({a.variant for a in instances}) == len(instances)
        group = [a for a in instances if a.category == instances[target].category]
        shared += sum(a.name == instances[target].name for a in group) >= 2
        target_categories[instances[target].category] += 1
    assert set(target_categories) == set(CATEGORIES)
    if level >= 2:
        assert shared >= 100, f"only {shared}/200 scenes share the target's name"


def test_choose_instances_given_category_and_errors(catalog):
    for seed in range(20):
        instances, target = choose_instances(catalog, 2, np.random.default_rng(seed), target_category="hardware")
        assert instances[target].category == "hardware"
    with pytest.raises(ValueError, match="target_category"):
        choose_instances(catalog, 2, np.random.default_rng(0), target_category="vegetable")
    with pytest.raises(ValueError, match="level"):
        choose_instances(catalog, 0, np.random.default_rng(0))
    with pytest.raises(ValueError, match="variants per category"):
        choose_instances(catalog, 1000, np.random.default_rng(0))


def test_determinism(catalog):
    for level in LEVELS:
        for seed in range(30):
            ladders = [ladder_or_none(synthetic_scene(catalog, level, seed)[0]) for _ in range(2)]
            assert ladders[0] == ladders[1]
    varied = {query_ladder(synthetic_scene(catalog, 1, seed)[0])[0].text for seed in range(30)}
    assert len(varied) > 10


def test_frames_and_noun_synonyms_all_used(catalog):
    frames, nouns_seen = set(), {}
    for seed in range(300):
        scene, _ = synthetic_scene(catalog, 1, seed)
        text = query_ladder(scene)[0].text
        frames.add(frame_of(text))
        asset = scene.objects[scene.target].asset
        noun = max((n for n in asset.nouns if f" {n}" in text), key=len)
        nouns_seen.setdefault(asset.variant, Counter())[noun] += 1
    assert len(FRAMES["seen"]) >= 40 and frames == set(FRAMES["seen"])
    for variant, seen in nouns_seen.items():
        asset = next(a for a in catalog if a.variant == variant)
        if len(asset.nouns) > 1 and seen.total() >= 12:
            assert len(seen) > 1, f"{variant}: only {seen} of {asset.nouns}"


def _object(asset, x, y):
    return SceneObject(asset, (x, y, 0.0), (1.0, 0.0, 0.0, 0.0))


def test_assign_attributes_positions_and_sizes(catalog):
    fruit = sorted((a for a in catalog if a.category == "fruit"), key=lambda a: np.prod(a.size_cm))
    small, large = fruit[0], fruit[-1]
    assert np.prod(large.size_cm) >= 1.3 * np.prod(small.size_cm)
    lateral = assign_attributes([small, large], np.array([[0.5, 0.10], [0.5, -0.10]]))
    assert (lateral[0]["position"], lateral[1]["position"]) == ("left", "right")
    assert (lateral[0]["size"], lateral[1]["size"]) == ("smaller", "larger")
    depth = assign_attributes([small, small, small], np.array([[0.3, 0.0], [0.45, 0.02], [0.6, 0.04]]))
    assert [d.get("position") for d in depth] == ["front", None, "back"]
    assert all("size" not in d for d in depth)
    three = assign_attributes([small, large, small], np.array([[0.5, 0.0], [0.5, 0.2], [0.5, -0.2]]))
    assert [d["position"] for d in three] == ["middle", "left", "right"]
    # Classes, not ranks: two fruit side by side on the left are both "left", both small ones "smaller".
    shared = assign_attributes([small, small, large], np.array([[0.4, 0.20], [0.55, 0.16], [0.5, -0.2]]))
    assert [d["position"] for d in shared] == ["left", "left", "right"]
    assert [d["size"] for d in shared] == ["smaller", "smaller", "larger"]
    close = assign_attributes([small, large], np.array([[0.50, 0.0], [0.58, 0.08]]))
    assert all("position" not in d for d in close)
    single = assign_attributes([small], np.array([[0.5, 0.0]]))
    assert set(single[0]) == {"category", "name", "color", "shape"}
    with pytest.raises(ValueError, match="positions_xy"):
        assign_attributes([small, large], np.zeros((3, 2)))


def test_search_sizes_and_preference_order():
    apple = {"category": "fruit", "name": "apple", "color": "red", "shape": "round"}
    lone = [apple, {"category": "soda can", "name": "coke can", "color": "red", "shape": "cylindrical"}]
    assert minimal_query_attributes(lone, 0) == {"name": "apple"}  # name before category
    color_or_size = [{**apple, "size": "larger"}, {**apple, "color": "green", "size": "smaller"}]
    assert minimal_query_attributes(color_or_size, 0) == {"name": "apple", "color": "red"}
    position_or_shape = [{**apple, "position": "left"}, {**apple, "shape": "oval", "position": "right"}]
    assert minimal_query_attributes(position_or_shape, 0) == {"name": "apple", "position": "left"}
    three = [apple, {**apple, "shape": "oval"}, {**apple, "color": "green"}]
    assert minimal_query_attributes(three, 0) == {"name": "apple", "color": "red", "shape": "round"}
    target = {**apple, "size": "larger"}
    four = [target, {**target, "size": "smaller"}, {**target, "shape": "oval"}, {**target, "color": "green"}]
    assert minimal_query_attributes(four, 0) == {"name": "apple", "color": "red", "size": "larger", "shape": "round"}
    with pytest.raises(ValueError, match="attrs\\[1\\]"):
        minimal_query_attributes([apple, {"color": "red"}], 0)


def test_middle_only_with_a_noun_covering_the_category():
    apple = {"category": "fruit", "name": "apple", "color": "red", "shape": "round"}
    # Two red apples and a red plum: among the apples, the middle fruit is not "in the middle".
    attrs = [
        {**apple, "position": "middle"},
        {**apple, "position": "left"},
        {**apple, "name": "plum", "position": "right"},
    ]
    assert minimal_query_attributes(attrs, 0) == {"category": "fruit", "position": "middle"}
    identical = [dict(apple), dict(apple)]
    assert minimal_query_attributes(identical, 0) is None


def test_ambiguous_target_raises(catalog):
    asset = next(a for a in catalog if a.category == "fruit")
    scene = Scene(objects=[_object(asset, 0.5, 0.0), _object(asset, 0.5, 0.01)], target=0, level=2, seed=0)
    xy = np.array([[0.5, 0.0], [0.5, 0.01]])
    for obj, attrs in zip(scene.objects, assign_attributes([asset, asset], xy), strict=True):
        obj.attributes = attrs
    with pytest.raises(AmbiguousTargetError):
        query_ladder(scene)


def test_render_query_word_order_and_errors():
    phrasing = Phrasing(template="Grab the {}.", noun="apple")
    attrs = {"name": "apple", "position": "left", "shape": "round", "color": "red", "size": "smaller"}
    assert render_query(attrs, phrasing) == "Grab the smaller red round apple on the left."
    relative = Phrasing(template="Grab the {}.", noun="apple", style="relative")
    assert render_query(attrs, relative) == "Grab the smaller apple that is red, round and on the left."
    appositive = Phrasing(template="Give me the {}.", noun="apple", style="appositive")
    assert render_query({"name": "apple", "color": "red"}, appositive) == "Give me the red one, the apple."
    assert render_query({"name": "apple"}, appositive) == "Give me the apple."
    with pytest.raises(ValueError, match="exactly one"):
        render_query({"name": "apple", "category": "fruit"}, phrasing)
    with pytest.raises(ValueError, match="position"):
        render_query({"name": "apple", "position": "above"}, phrasing)


def test_scene_records_validate():
    asset = assets.catalog()[0]
    obj = _object(asset, 0.5, 0.1)
    assert obj.pose.shape == (7,) and obj.pose[0] == 0.5
    with pytest.raises(ValueError, match="quaternion"):
        SceneObject(asset, (0.5, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="position"):
        SceneObject(asset, (0.5, np.nan, 0.0), (1.0, 0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="target"):
        Scene(objects=[obj], target=1, level=1, seed=0)


def test_odd_wordings_avoided():
    rng = np.random.default_rng(0)
    for _ in range(50):
        orange = choose_phrasing(("orange",), rng, values={"color": "orange", "shape": "round"})
        assert render_query({"name": "orange", "color": "orange"}, orange).count("orange") == 2
        assert "orange-colored" in render_query({"name": "orange", "color": "orange"}, orange)
        pear = choose_phrasing(("pear",), rng, values={"shape": "pear-shaped"})
        assert "pear-shaped" not in render_query({"name": "pear", "shape": "pear-shaped"}, pear)
        jam = choose_phrasing(("jam jar", "jar of jam", "jam"), rng, values={"size": "larger"})
        assert jam.noun != "jam"
    with pytest.raises(ValueError, match="phrasing"):
        choose_phrasing(("apple",), rng, phrasing="poetic")


def test_novel_vocabulary_apart_from_seen():
    assert not set(FRAMES["seen"]) & set(FRAMES["novel"])
    assert len(FRAMES["seen"]) + len(FRAMES["novel"]) >= 40
    assert all(frame_of(frame.replace("{}", "red apple")) == frame for split in PHRASINGS for frame in FRAMES[split])
    for key, table in VALUE_WORDS["novel"].items():
        for value, words in table.items():
            assert not set(words) & set(value_words(key, value, "seen")), (key, value)


def test_camera_frame_positions():
    xy = np.array([[0.4, 0.2], [0.6, -0.1]])
    down = np.eye(4)  # the top view: image right = world -y, image down = world -x
    down[:3, :3] = np.column_stack([[0, -1, 0], [-1, 0, 0], [0, 0, -1]])
    assert np.allclose(camera_frame_xy(xy, down), xy)  # the robot's own frame
    mirrored = np.eye(4)  # the left view: image right = world +y, image up = world -x
    mirrored[:3, :3] = np.column_stack([[0, 1, 0], [1, 0, 0], [0, 0, -1]])
    assert np.allclose(camera_frame_xy(xy, mirrored), -xy)
    with pytest.raises(ValueError, match="vertical"):
        camera_frame_xy(xy, np.eye(4)[[2, 1, 0, 3]])
