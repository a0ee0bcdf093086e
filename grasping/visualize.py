"""Pictures of grasps: the hand model's outline projected into the camera image, and a 3-D view."""

from __future__ import annotations

import cv2
import numpy as np

from grasping import hand_model as hand
from grasping.pointcloud import validate_camera
from grasping.pose import GraspPose

# Corner pairs of a box whose corner index is 4*sx + 2*sy + sz (see hand_model.box_corners_world).
_BOX_EDGES = ((0, 1), (2, 3), (4, 5), (6, 7), (0, 2), (1, 3), (4, 6), (5, 7), (0, 4), (1, 5), (2, 6), (3, 7))


def _project(points: np.ndarray, intrinsics: np.ndarray, camera_pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pixel coordinates (N, 2) and whether each point is in front of the camera."""
    camera = (points - camera_pose[:3, 3]) @ camera_pose[:3, :3]
    in_front = camera[:, 2] > 1e-4
    pixels = camera @ intrinsics.T
    return pixels[:, :2] / np.where(in_front, pixels[:, 2], 1.0)[:, None], in_front


def draw_grasp(
    rgb: np.ndarray,
    grasp: GraspPose,
    intrinsics: np.ndarray,
    camera_pose: np.ndarray,
    colour: tuple[int, int, int] = (0, 255, 0),
    thickness: int = 2,
    label: str | None = None,
    draw_palm: bool = False,
) -> np.ndarray:
    """A copy of ``rgb`` with the grasp drawn at its pose: both finger boxes at the grasp width, the
    line between them (the closing axis), a dot at the TCP and a line back along the approach;
    ``draw_palm`` adds the palm box (large in a top view, as it is nearer the camera)."""
    image = np.asarray(rgb)
    if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
        raise ValueError(f"rgb must be a (H, W, 3) uint8 image, got shape {image.shape} dtype {image.dtype}")
    K, pose = validate_camera(intrinsics, camera_pose)
    canvas = np.ascontiguousarray(image.copy())
    origin = hand.hand_origin(grasp.position, grasp.rotation)
    dim = tuple(int(c * 0.6) for c in colour)
    boxes = (*hand.finger_boxes(grasp.width), *((hand.PALM,) if draw_palm else ()))
    for box in boxes:
        corners = hand.box_corners_world(box, origin, grasp.rotation)
        pixels, in_front = _project(corners, K, pose)
        box_colour = colour if box.name.startswith("finger") else dim
        for a, b in _BOX_EDGES:
            if in_front[a] and in_front[b]:
                start, end = (tuple(np.round(pixels[i]).astype(int)) for i in (a, b))
                cv2.line(canvas, start, end, box_colour, thickness, cv2.LINE_AA)
    half = grasp.width / 2 * grasp.finger_axis
    key_points = np.stack(
        [grasp.position - 0.08 * grasp.approach, grasp.position, grasp.position - half, grasp.position + half]
    )
    ends, in_front = _project(key_points, K, pose)
    if in_front.all():
        back, tcp, finger_a, finger_b = (tuple(np.round(p).astype(int)) for p in ends)
        cv2.line(canvas, finger_a, finger_b, colour, 1, cv2.LINE_AA)
        cv2.line(canvas, back, tcp, (255, 255, 0), 1, cv2.LINE_AA)
        cv2.circle(canvas, tcp, 3, (255, 0, 255), -1, cv2.LINE_AA)
        if label:
            cv2.putText(canvas, label, (tcp[0] + 6, tcp[1] - 6), cv2.FONT_HERSHEY_SIMPLEX, 0.45, colour, 1, cv2.LINE_AA)
    return canvas


def plot_grasp_3d(target_points: np.ndarray, scene_points: np.ndarray, grasp: GraspPose | None = None, ax=None):
    """Matplotlib 3-D scatter of the clouds with the hand boxes' edges; returns the Axes."""
    import matplotlib.pyplot as plt

    if ax is None:
        ax = plt.figure(figsize=(6, 5)).add_subplot(projection="3d")
    for points, colour in ((scene_points, "0.6"), (target_points, "tab:red")):
        if len(points):
            step = max(1, len(points) // 4000)
            ax.scatter(*points[::step].T, s=1, c=colour)
    if grasp is not None:
        origin = hand.hand_origin(grasp.position, grasp.rotation)
        for box in (hand.PALM, *hand.finger_boxes(grasp.width)):
            corners = hand.box_corners_world(box, origin, grasp.rotation)
            for a, b in _BOX_EDGES:
                ax.plot(*corners[[a, b]].T, c="tab:green", lw=1)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    return ax
