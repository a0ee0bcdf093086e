"""The antipodal grasp planner on analytic RGB-D scenes, the GraspPose contract, the planner plug-in."""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest

from grasping import (
    FAILURE_NO_GRASP,
    FAILURE_NO_POINTS,
    MAX_WIDTH,
    AntipodalGraspSampler,
    GraspObservation,
    GraspPlanner,
    GraspPose,
    compute_grasp_plan,
    draw_grasp,
    plan_grasp,
)
from grasping import hand_model as hand
from grasping.synthetic import Shape, SyntheticView, render, top_down_camera

K, POSE = top_down_camera()
TOP_DOWN = np.array([0.0, 1.0, 0.0, 0.0])  # wxyz: 180 deg about x, approach = world -z


@cache
def _view(*shapes: Shape) -> SyntheticView:
    return render(list(shapes), K, POSE)


def _solid_points(shape: Shape, spacing: float = 0.003) -> np.ndarray:
    """Points filling the shape's volume (for checks independent of the planner's column model)."""
    half = np.asarray(shape.size) / 2
    axes = [np.arange(-h, h + 1e-9, spacing) for h in half]
    local = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    if shape.kind == "cylinder":
        local = local[np.linalg.norm(local[:, :2], axis=1) <= half[0]]
    elif shape.kind == "sphere":
        local = local[np.linalg.norm(local, axis=1) <= half[0]]
    c, s = np.cos(shape.yaw), np.sin(shape.yaw)
    rotation = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return local @ rotation.T + np.array([*shape.centre_xy, half[2]])


def _parts_containing(grasp: GraspPose, points: np.ndarray, parts: tuple[hand.Box, ...]) -> list[str]:
    origin = hand.hand_origin(grasp.position, grasp.rotation)
    local = (points - origin) @ grasp.rotation
    return [box.name for box in parts if np.all(np.abs(local - box.centre) <= box.half_extents, axis=1).any()]


def _extent_across(shape: Shape, axis: np.ndarray) -> float:
    if shape.kind != "box":
        return shape.size[0]
    c, s = np.cos(shape.yaw), np.sin(shape.yaw)
    return abs(axis[:2] @ [c, s]) * shape.size[0] + abs(axis[:2] @ [-s, c]) * shape.size[1]


@pytest.mark.parametrize(
    "shape",
    [
        Shape("box", (0.47, 0.03), (0.04, 0.06, 0.05), yaw=0.5),
        Shape("cylinder", (0.52, -0.06), (0.066, 0.066, 0.122)),
        Shape("sphere", (0.42, 0.10), (0.075, 0.075, 0.075)),
        Shape("box", (0.50, 0.0), (0.076, 0.14, 0.07), yaw=-0.3),
        Shape("cylinder", (0.45, -0.02), (0.053, 0.053, 0.20)),
    ],
    ids=["box", "can", "apple", "container", "spray-bottle"],
)
def test_best_grasp_is_centred_wide_enough_and_clear(shape: Shape) -> None:
    view = _view(shape)
    grasps = plan_grasp(view.mask(0), view.depth, K, POSE)
    assert grasps, "a lone graspable object must get a grasp"
    assert [g.score for g in grasps] == sorted((g.score for g in grasps), reverse=True)
    best = grasps[0]
    assert np.linalg.norm(best.position[:2] - shape.centre_xy) < 0.01
    assert _extent_across(shape, best.finger_axis) < best.width <= MAX_WIDTH
    assert best.approach[2] < -0.7  # from above
    assert 0 < best.position[2] < shape.size[2]
    solid = _solid_points(shape)
    for grasp in grasps:
        assert not _parts_containing(grasp, solid, hand.hand_boxes(grasp.width)), "the hand must not enter the object"
        origin = hand.hand_origin(grasp.position, grasp.rotation)
        for box in hand.hand_boxes(grasp.width):
            clearance = AntipodalGraspSampler().table_clearance
            assert hand.box_corners_world(box, origin, grasp.rotation)[:, 2].min() >= clearance - 1e-9


def test_no_part_of_the_hand_enters_a_neighbour_3cm_away() -> None:
    target = Shape("box", (0.47, 0.0), (0.04, 0.05, 0.06))
    # Neighbours 3 cm away on both sides of the narrow axis: the fingers must fit between them.
    left = Shape("box", (0.47 - 0.02 - 0.03 - 0.02, 0.0), (0.04, 0.08, 0.12))
    right = Shape("cylinder", (0.47 + 0.02 + 0.03 + 0.033, 0.0), (0.066, 0.066, 0.122))
    view = _view(target, left, right)
    grasps = plan_grasp(view.mask(0), view.depth, K, POSE)
    assert grasps
    obstacles = np.concatenate([_solid_points(left), _solid_points(right)])
    for grasp in grasps:
        assert not _parts_containing(grasp, obstacles, hand.hand_boxes(grasp.width))
        origin = hand.hand_origin(grasp.position, grasp.rotation)
        lowest = min(
            hand.box_corners_world(b, origin, grasp.rotation)[:, 2].min() for b in hand.finger_boxes(grasp.width)
        )
        assert lowest > 0.0


def test_too_wide_box_gives_no_grasp() -> None:
    view = _view(Shape("box", (0.48, 0.0), (0.10, 0.10, 0.05), yaw=0.2))
    plan = compute_grasp_plan(view.mask(0), view.depth, K, POSE)
    assert plan.grasps == []
    assert plan.failure == FAILURE_NO_GRASP
    assert plan.target_point_count > 1000


def test_empty_and_tiny_masks_give_no_points() -> None:
    view = _view(Shape("box", (0.48, 0.0), (0.04, 0.05, 0.05)))
    tiny = np.zeros_like(view.mask(0))
    rows, cols = np.nonzero(view.mask(0))
    tiny[rows[len(rows) // 2] : rows[len(rows) // 2] + 4, cols[len(cols) // 2] : cols[len(cols) // 2] + 4] = 1
    for mask in (np.zeros_like(view.mask(0)), tiny):
        plan = compute_grasp_plan(mask, view.depth, K, POSE)
        assert plan.grasps == [] and plan.failure == FAILURE_NO_POINTS
        assert plan_grasp(mask, view.depth, K, POSE) == []


@pytest.mark.parametrize(
    ("change", "field"),
    [
        ({"mask": np.zeros((5, 5), np.uint8)}, "mask"),
        ({"depth": np.zeros((480, 640), np.int32)}, "depth"),
        ({"intrinsics": np.full((3, 3), np.nan)}, "intrinsics"),
        ({"camera_pose": np.eye(3)}, "camera_pose"),
        ({"camera_pose": np.diag([1.0, 1.0, 2.0, 1.0])}, "camera_pose"),
    ],
)
def test_plan_grasp_rejects_bad_inputs(change: dict, field: str) -> None:
    view = _view(Shape("box", (0.48, 0.0), (0.04, 0.05, 0.05)))
    arguments = {"mask": view.mask(0), "depth": view.depth, "intrinsics": K, "camera_pose": POSE} | change
    with pytest.raises(ValueError, match=field):
        plan_grasp(**arguments)


def test_grasp_pose_validates_every_field() -> None:
    with pytest.raises(ValueError, match="position"):
        GraspPose(np.array([0.5, np.nan, 0.1]), TOP_DOWN, 0.05)
    with pytest.raises(ValueError, match="position"):
        GraspPose(np.array([0.5, 0.0]), TOP_DOWN, 0.05)
    with pytest.raises(ValueError, match="quaternion"):
        GraspPose(np.array([0.5, 0.0, 0.1]), np.array([0.0, 0.0, 0.0, 2.0]), 0.05)
    with pytest.raises(ValueError, match="quaternion"):
        GraspPose(np.array([0.5, 0.0, 0.1]), np.array([np.inf, 0.0, 0.0, 0.0]), 0.05)
    with pytest.raises(ValueError, match="width"):
        GraspPose(np.array([0.5, 0.0, 0.1]), TOP_DOWN, 0.09)
    with pytest.raises(ValueError, match="width"):
        GraspPose(np.array([0.5, 0.0, 0.1]), TOP_DOWN, -0.01)
    with pytest.raises(ValueError, match="width"):
        GraspPose.from_action(np.array([0.5, 0.0, 0.1, 0.0, 1.0, 0.0, 0.0, np.nan]))
    with pytest.raises(ValueError, match="action"):
        GraspPose.from_action(np.zeros(7))


def test_action_round_trip_and_frame() -> None:
    grasp = GraspPose(np.array([0.5, 0.1, 0.05]), TOP_DOWN, 0.06, score=0.7)
    action = grasp.to_action()
    assert action.shape == (8,)
    again = GraspPose.from_action(action)
    np.testing.assert_allclose(again.to_action(), action)
    np.testing.assert_allclose(grasp.approach, [0.0, 0.0, -1.0], atol=1e-12)
    np.testing.assert_allclose(grasp.finger_axis, [0.0, -1.0, 0.0], atol=1e-12)
    tilted = GraspPose.from_rotation(grasp.position, grasp.rotation @ _rotation_about_y(0.6), 0.04)
    np.testing.assert_allclose(tilted.rotation, grasp.rotation @ _rotation_about_y(0.6), atol=1e-12)


def _rotation_about_y(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def test_same_seed_same_grasps() -> None:
    shapes = (
        Shape("box", (0.47, 0.03), (0.04, 0.06, 0.05), yaw=0.5),
        Shape("cylinder", (0.55, 0.12), (0.066, 0.066, 0.122)),
    )
    view = _view(*shapes)
    first = [g.to_action() for g in plan_grasp(view.mask(0), view.depth, K, POSE, rng=7)]
    second = [g.to_action() for g in plan_grasp(view.mask(0), view.depth, K, POSE, rng=np.random.default_rng(7))]
    np.testing.assert_array_equal(np.array(first), np.array(second))


class _FixedPlanner:
    def sample(self, observation: GraspObservation, rng: np.random.Generator) -> list[GraspPose]:
        centre = observation.target_points.mean(axis=0)
        return [GraspPose(centre, TOP_DOWN, 0.05, score=0.2), GraspPose(centre, TOP_DOWN, 0.07, score=0.9)]


def test_a_custom_planner_plugs_in() -> None:
    view = _view(Shape("box", (0.48, 0.0), (0.04, 0.05, 0.05)))
    planner = _FixedPlanner()
    assert isinstance(planner, GraspPlanner)
    grasps = plan_grasp(view.mask(0), view.depth, K, POSE, planner=planner)
    assert [g.width for g in grasps] == [0.07, 0.05]


def test_draw_grasp_marks_the_image_without_touching_the_input() -> None:
    shape = Shape("cylinder", (0.52, -0.06), (0.066, 0.066, 0.122))
    view = _view(shape)
    grasp = plan_grasp(view.mask(0), view.depth, K, POSE)[0]
    original = view.rgb.copy()
    picture = draw_grasp(view.rgb, grasp, K, POSE)
    assert picture.shape == view.rgb.shape and picture.dtype == np.uint8
    np.testing.assert_array_equal(view.rgb, original)
    changed = np.any(picture != view.rgb, axis=2)
    assert changed.sum() > 200
    # The drawing sits on the object, not somewhere else in the frame.
    rows, cols = np.nonzero(changed)
    object_rows, object_cols = np.nonzero(view.mask(0))
    assert abs(np.median(rows) - object_rows.mean()) < 40 and abs(np.median(cols) - object_cols.mean()) < 40
    with pytest.raises(ValueError, match="rgb"):
        draw_grasp(view.rgb[..., 0], grasp, K, POSE)
