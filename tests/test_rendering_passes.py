"""CameraRenderer's one-pass depth and segmentation: the same images as mujoco.Renderer's separate passes."""

import numpy as np
import pytest

from hifics_sim import rendering
from hifics_sim.env import HiFiCSGraspEnv
from hifics_sim.rendering import CameraRenderer

SMALL = (160, 120)


@pytest.fixture(scope="module")
def world():
    env = HiFiCSGraspEnv(level=3, image_size=SMALL)
    env.reset(seed=4)
    yield env.world
    env.close()


def frames(renderer: CameraRenderer, data, fused: bool):
    renderer.fuse_passes = fused
    try:
        return renderer.render(data, "wrist"), renderer.render(data, "overview")
    finally:
        renderer.fuse_passes = True


@pytest.mark.parametrize("quality", ["fast", "high"])  # high: multisampling, shadows and reflections
def test_fused_pass_equals_the_separate_passes(world, quality):
    with CameraRenderer(world.model, *SMALL, quality=quality) as renderer:
        renderer.set_geom_objects(world.scene_index_of_geoms())
        assert renderer.fuse_passes
        for fused, separate in zip(
            frames(renderer, world.data, True), frames(renderer, world.data, False), strict=True
        ):
            assert np.array_equal(fused.rgb, separate.rgb)
            assert np.array_equal(fused.depth, separate.depth)  # the Renderer's own depth pass, bit for bit
            assert np.array_equal(fused.segmentation, separate.segmentation)
            assert (fused.segmentation >= 0).any()
        assert renderer.fuse_passes  # the first fused render's own check passed


def test_a_fused_segmentation_that_differs_falls_back_with_a_warning(world, monkeypatch):
    with CameraRenderer(world.model, *SMALL) as renderer:
        renderer.set_geom_objects(world.scene_index_of_geoms())
        separate = frames(renderer, world.data, False)[0]
        # Every pixel decoded as ID 0 (background): not what the segmentation pass saw.
        monkeypatch.setattr(rendering, "_decode_segids", lambda ids: np.zeros(ids.shape[:2], dtype=np.int32))
        with pytest.warns(RuntimeWarning, match="rendering them separately"):
            frame = renderer.render(world.data, "wrist")
        assert not renderer.fuse_passes
        assert np.array_equal(frame.segmentation, separate.segmentation)
