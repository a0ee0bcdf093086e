"""Physical scene sampling: what the image shows of the target (occlusion and the frame border)."""

from __future__ import annotations

import numpy as np
import pytest

from assets import get_asset
from hifics_sim.robot import WORKSPACE_X, WORKSPACE_Y
from hifics_sim.world import TabletopWorld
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
