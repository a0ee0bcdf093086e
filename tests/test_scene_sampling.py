"""Physical scene sampling: what the image shows of the target (occlusion and the frame border)."""

from __future__ import annotations

import numpy as np
import pytest

from assets import CATEGORIES, SPLITS, get_asset
from hifics_sim.robot import WORKSPACE_X, WORKSPACE_Y
from hifics_sim.world import TabletopWorld, _disjoint_groups
from scenes import sample_scene
from scenes.placement import yaw_quaternion
from scenes.sampling import MIN_TARGET_IN_FRAME, MIN_TARGET_VISIBLE


@pytest.fixture(scope="module")
def world():
    world = TabletopWorld()
    yield world
    world.close()


def test_in_frame_fraction_sees_the_border_cut_a_tall_bottle(world):
    bottle = get_asset("spray_bottle_white")
    fractions = {}
    for name, xy in {"centre": (0.48, 0.0), "corner": (WORKSPACE_X[1] - 0.04, WORKSPACE_Y[1] - 0.04)}.items():
        world.settle_layout([bottle], np.array([xy]), np.array([yaw_quaternion(0.0)]))
        fractions[name] = world.in_frame_fraction(0)
    assert fractions["centre"] > 0.99
    # 21 cm tall near the far corner: its top leans out of the picture in perspective.
    assert fractions["corner"] < MIN_TARGET_IN_FRAME
    with pytest.raises(ValueError, match="index"):
        world.in_frame_fraction(1)


@pytest.mark.parametrize("level", [1, 3])
def test_sampled_targets_are_whole_in_the_picture(world, level):
    for seed in range(4):
        scene = sample_scene(level, seed, "spray bottle", world=world)
        assert world.in_frame_fraction(scene.target) >= MIN_TARGET_IN_FRAME
        visible = world.visible_fractions()
        assert visible[scene.target] >= MIN_TARGET_VISIBLE


@pytest.mark.parametrize("objects", SPLITS)
def test_the_target_comes_from_the_object_split_asked_for(world, objects):
    splits_seen = set()
    for seed in range(3):
        for category in CATEGORIES:
            scene = sample_scene(3, seed, category, objects=objects, world=world)
            splits = [obj.asset.split for obj in scene.objects]
            assert splits[scene.target] == objects and scene.objects[scene.target].asset.category == category
            if objects == "seen":
                assert set(splits) == {"seen"}  # seen scenes are what training images show
            splits_seen.update(splits)
    if objects != "seen":
        assert "seen" in splits_seen  # novel targets meet distractors of every split


def test_object_splits_are_deterministic_and_distinct(world):
    def layout(objects: str) -> list[tuple[str, tuple[float, ...]]]:
        scene = sample_scene(2, 7, objects=objects, world=world)
        return [(obj.asset.variant, obj.position) for obj in scene.objects]

    assert layout("novel-class") == layout("novel-class")
    assert layout("novel-class") != layout("seen")
    with pytest.raises(ValueError, match=r"objects must be one of \('seen', 'novel-instance', 'novel-class'\)"):
        sample_scene(1, 0, objects="unseen", world=world)


def test_visible_fractions_from_shared_alone_renders_equal_one_render_per_object(world):
    for seed in range(3):
        sample_scene(3, seed, world=world)
        qpos = world.data.qpos.copy()
        fractions = world.visible_fractions()
        assert np.array_equal(world.data.qpos, qpos)
        renderer = world._visibility_renderer
        together = renderer.render(world.data, "wrist", rgb=False, depth=False).segmentation
        alone = [int((world._render_only(renderer, [k]) == k).sum()) for k in range(len(world.active))]
        assert np.array_equal(fractions, [(together == k).sum() / n if n else 0.0 for k, n in enumerate(alone)])
        assert len(_disjoint_groups(world._image_boxes(renderer))) < len(world.active) / 2


def test_disjoint_groups_never_share_an_overlapping_box():
    boxes = np.array(
        [[0, 0, 10, 10], [5, 5, 15, 15], [11, 0, 20, 4], [-np.inf, -np.inf, np.inf, np.inf], [10, 10, 12, 12]]
    )
    assert _disjoint_groups(boxes) == [[0, 2], [1], [3], [4]]  # touching boxes (an edge shared) overlap
