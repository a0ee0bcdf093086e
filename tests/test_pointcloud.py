"""mask + depth -> world points, on analytic RGB-D where every true surface is known."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from grasping import mask_to_points, scene_points
from grasping.synthetic import Shape, render, surface_distance, top_down_camera

K, POSE = top_down_camera()
BOX = Shape("box", (0.45, 0.05), (0.05, 0.07, 0.06), yaw=0.4)
CAN = Shape("cylinder", (0.55, -0.08), (0.066, 0.066, 0.122))
APPLE = Shape("sphere", (0.40, -0.12), (0.075, 0.075, 0.075))
VIEW = render([BOX, CAN, APPLE], K, POSE)


@pytest.mark.parametrize("index", [0, 1, 2])
def test_points_lie_on_the_true_surface(index: int) -> None:
    shape = (BOX, CAN, APPLE)[index]
    points = mask_to_points(VIEW.mask(index), VIEW.depth, K, POSE)
    assert len(points) > 1000
    assert surface_distance(shape, points).max() < 0.002
    # Any sensible reconstruction of a top view covers the object's top.
    assert points[:, 2].max() == pytest.approx(shape.size[2], abs=0.002)


def test_erosion_removes_the_mask_edge() -> None:
    kept = mask_to_points(VIEW.mask(0), VIEW.depth, K, POSE, erode_px=0)
    eroded = mask_to_points(VIEW.mask(0), VIEW.depth, K, POSE, erode_px=3)
    assert len(eroded) < len(kept)
    # Project back: every surviving pixel is more than three pixels inside the mask.
    camera = (eroded - POSE[:3, 3]) @ POSE[:3, :3]
    pixels = np.round((camera @ K.T)[:, :2] / camera[:, 2:]).astype(int)
    inside = cv2.distanceTransform(VIEW.mask(0), cv2.DIST_L2, 3)
    assert inside[pixels[:, 1], pixels[:, 0]].min() > 3


def test_mask_spilling_onto_table_and_a_taller_neighbour_is_cleaned() -> None:
    # The neighbour stands 1 cm away, nearer the camera axis, its facing side hidden from the camera.
    target = Shape("box", (0.55, 0.0), (0.04, 0.04, 0.04))
    neighbour = Shape("box", (0.50, 0.0), (0.04, 0.04, 0.10))
    view = render([target, neighbour], K, POSE)
    sloppy = cv2.dilate(view.mask(0), np.ones((3, 3), np.uint8), iterations=8)
    spill = (sloppy.astype(bool) & (view.labels == 1)).sum()
    assert spill > 0.15 * view.mask(0).sum()  # the mask really covers a strip of the neighbour's top
    points = mask_to_points(sloppy, view.depth, K, POSE)
    assert len(points) > 1000
    assert surface_distance(target, points).max() < 0.002
    assert points[:, 2].min() > 0.004  # no table points


def test_flying_pixels_are_rejected() -> None:
    depth = VIEW.depth.copy()
    rows, cols = np.nonzero(VIEW.mask(1))
    picks = np.random.default_rng(3).choice(len(rows), size=20, replace=False)
    depth[rows[picks], cols[picks]] = 0.25  # 13 cm above the can's top
    points = mask_to_points(VIEW.mask(1), depth, K, POSE)
    assert surface_distance(CAN, points).max() < 0.002


def test_empty_mask_gives_no_points() -> None:
    points = mask_to_points(np.zeros_like(VIEW.mask(0)), VIEW.depth, K, POSE)
    assert points.shape == (0, 3)


def test_invalid_depth_is_ignored() -> None:
    depth = VIEW.depth.copy()
    depth[VIEW.mask(0).astype(bool)] = np.inf
    assert mask_to_points(VIEW.mask(0), depth, K, POSE).shape == (0, 3)


def test_scene_points_are_the_other_objects_only() -> None:
    points = scene_points(VIEW.mask(0), VIEW.depth, K, POSE)
    others = np.minimum(surface_distance(CAN, points), surface_distance(APPLE, points))
    assert len(points) > 1000
    assert others.max() < 0.002
    assert surface_distance(BOX, points).min() > 0.01
    assert points[:, 2].min() > 0.004


def _camera_pose_scaled() -> np.ndarray:
    pose = POSE.copy()
    pose[:3, :3] *= 1.1
    return pose


@pytest.mark.parametrize(
    ("mask", "depth", "intrinsics", "camera_pose", "field"),
    [
        (np.zeros((10, 10), np.uint8), VIEW.depth, K, POSE, "mask"),
        (VIEW.mask(0).astype(np.float32), VIEW.depth, K, POSE, "mask"),
        (VIEW.mask(0), (VIEW.depth * 1000).astype(np.uint16), K, POSE, "depth"),
        (VIEW.mask(0), VIEW.depth, np.where(np.eye(3) == 1, np.nan, K), POSE, "intrinsics"),
        (VIEW.mask(0), VIEW.depth, np.diag([-500.0, 500.0, 1.0]), POSE, "intrinsics"),
        (VIEW.mask(0), VIEW.depth, K, POSE[:3], "camera_pose"),
        (VIEW.mask(0), VIEW.depth, K, _camera_pose_scaled(), "camera_pose"),
        (VIEW.mask(0), VIEW.depth, K, np.where(np.eye(4) == 1, np.inf, POSE), "camera_pose"),
    ],
)
def test_bad_inputs_raise_value_error_naming_the_field(mask, depth, intrinsics, camera_pose, field: str) -> None:
    for function in (mask_to_points, scene_points):
        with pytest.raises(ValueError, match=field):
            function(mask, depth, intrinsics, camera_pose)
