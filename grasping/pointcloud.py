"""Mask + planar depth -> world-frame point clouds of the target object and of the rest of the scene.

Camera convention (project-wide): ``camera_pose`` is the 4x4 world-from-camera transform with OpenCV
axes (+x right, +y down, +z along the optical axis); ``intrinsics`` K maps camera coordinates to
pixels, (u, v, 1)^T ~ K p, u the column, v the row. Depth is planar z in metres; non-finite or
non-positive depth means "nothing hit".
"""

from __future__ import annotations

import cv2
import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

TABLE_HEIGHT = 0.0  # world z of the table top (hifics_sim.robot builds the table there: TABLE_TOP_Z)
# Points this close to the table top are the table seen through a mask edge, not the object.
MIN_HEIGHT_ABOVE_TABLE = 0.004
# 8-neighbour pixel offsets (row, column).
_NEIGHBOURS = ((-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1))


def validate_camera(intrinsics: np.ndarray, camera_pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return float64 copies of K and the pose; ValueError naming the field when either is malformed."""
    K = np.asarray(intrinsics, dtype=np.float64)
    if K.shape != (3, 3):
        raise ValueError(f"intrinsics must have shape (3, 3), got {K.shape}")
    if not np.all(np.isfinite(K)):
        raise ValueError("intrinsics must be finite (found NaN or inf)")
    if K[0, 0] <= 0 or K[1, 1] <= 0:
        raise ValueError(f"intrinsics focal lengths must be positive, got fx={K[0, 0]}, fy={K[1, 1]}")
    if not np.allclose(K[2], [0.0, 0.0, 1.0]) or K[1, 0] != 0.0:
        raise ValueError(f"intrinsics must be upper-triangular with last row (0, 0, 1), got {K.tolist()}")
    pose = np.asarray(camera_pose, dtype=np.float64)
    if pose.shape != (4, 4):
        raise ValueError(f"camera_pose must have shape (4, 4), got {pose.shape}")
    if not np.all(np.isfinite(pose)):
        raise ValueError("camera_pose must be finite (found NaN or inf)")
    if not np.allclose(pose[3], [0.0, 0.0, 0.0, 1.0], atol=1e-9):
        raise ValueError(f"camera_pose last row must be (0, 0, 0, 1), got {pose[3].tolist()}")
    rotation = pose[:3, :3]
    if not np.allclose(rotation.T @ rotation, np.eye(3), atol=1e-4) or np.linalg.det(rotation) < 0:
        raise ValueError("camera_pose rotation must be orthonormal with det +1 (a rigid transform)")
    return K, pose


def validate_rgbd(
    mask: np.ndarray | None, depth: np.ndarray, intrinsics: np.ndarray, camera_pose: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Check the planner's image inputs; return (mask bool, depth float64, K, pose).

    mask: (H, W) bool or uint8 (nonzero = object), same shape as depth; None means "all pixels".
    depth: (H, W) float32/float64 metres. Raises ValueError naming the first bad field.
    """
    depth_array = np.asarray(depth)
    if depth_array.ndim != 2:
        raise ValueError(f"depth must be a (H, W) array, got shape {depth_array.shape}")
    if depth_array.dtype not in (np.float32, np.float64):
        raise ValueError(f"depth must be float32 or float64 metres, got dtype {depth_array.dtype}")
    if mask is None:
        mask_bool = np.ones(depth_array.shape, dtype=bool)
    else:
        mask_array = np.asarray(mask)
        if mask_array.shape != depth_array.shape:
            raise ValueError(f"mask shape {mask_array.shape} must match depth shape {depth_array.shape}")
        if mask_array.dtype not in (np.bool_, np.uint8):
            raise ValueError(f"mask must be bool or uint8, got dtype {mask_array.dtype}")
        mask_bool = mask_array.astype(bool)
    K, pose = validate_camera(intrinsics, camera_pose)
    return mask_bool, depth_array.astype(np.float64), K, pose


def backproject(
    depth: np.ndarray, intrinsics: np.ndarray, camera_pose: np.ndarray, pixels: np.ndarray, above_z: float | None = None
) -> np.ndarray:
    """World points (N, 3) of the selected pixels; ``pixels`` is a (H, W) bool selection of valid depth.

    ``above_z`` keeps only points with world z > ``above_z``, tested before x and y are computed
    (a scene cloud is mostly table, which this skips).
    """
    rows, cols = np.nonzero(pixels)
    z = depth[rows, cols]
    fx, skew, cx = intrinsics[0]
    fy, cy = intrinsics[1, 1:]
    y = (rows - cy) / fy
    x = (cols - cx - skew * y) / fx
    # world = R (x z, y z, z) + t, written out per axis: much faster than a (N, 3) matmul here.
    R, t = camera_pose[:3, :3], camera_pose[:3, 3]
    world_z = z * (R[2, 0] * x + R[2, 1] * y + R[2, 2]) + t[2]
    if above_z is not None:
        keep = world_z > above_z
        x, y, z, world_z = x[keep], y[keep], z[keep], world_z[keep]
    return np.column_stack([*(z * (R[i, 0] * x + R[i, 1] * y + R[i, 2]) + t[i] for i in range(2)), world_z])


def valid_depth(depth: np.ndarray) -> np.ndarray:
    return np.isfinite(depth) & (depth > 0)


def _depth_discontinuities(depth: np.ndarray, region: np.ndarray, max_jump: float) -> np.ndarray:
    """Pixels of ``region`` whose depth differs by more than ``max_jump`` from an 8-neighbour in ``region``.

    Only neighbours inside the region count, so an object's silhouette against the table is kept
    while a mask that spills across an object boundary loses the pixels on both sides of the jump.
    """
    rejected = np.zeros_like(region)
    rows, cols = np.nonzero(region)
    if rows.size == 0:
        return rejected
    # Work on the region's bounding box only: masks cover a small part of the frame.
    r0, r1, c0, c1 = rows.min(), rows.max() + 1, cols.min(), cols.max() + 1
    window = np.where(region[r0:r1, c0:c1], depth[r0:r1, c0:c1], np.nan)
    padded = np.pad(window, 1, constant_values=np.nan)
    height, width = window.shape
    worst = np.zeros_like(window)
    for dr, dc in _NEIGHBOURS:
        jump = np.abs(window - padded[1 + dr : 1 + dr + height, 1 + dc : 1 + dc + width])
        worst = np.fmax(worst, jump)  # fmax ignores the NaN of pixels outside the region
    rejected[r0:r1, c0:c1] = worst > max_jump
    return rejected & region


def cell_index(points: np.ndarray, cell: float) -> tuple[np.ndarray, int]:
    """Dense index (N,) of each point's grid cell (over the points' columns) and the number of cells, in key order."""
    keys = np.floor(points / cell).astype(np.int64)
    keys -= keys.min(axis=0)
    spans = keys.max(axis=0) + 1
    linear = np.zeros(len(points), dtype=np.int64)
    for axis in range(points.shape[1]):  # one int64 key per cell: far faster to unique than rows
        linear = linear * spans[axis] + keys[:, axis]
    unique, index = np.unique(linear, return_inverse=True)
    return index.ravel(), len(unique)


def voxel_downsample(points: np.ndarray, voxel_size: float) -> np.ndarray:
    """Mean point per occupied voxel, ordered by voxel index (deterministic)."""
    if len(points) == 0:
        return points.reshape(0, 3)
    index, count = cell_index(points, voxel_size)
    sums = np.stack([np.bincount(index, weights=points[:, axis], minlength=count) for axis in range(3)], axis=1)
    return sums / np.bincount(index, minlength=count)[:, None]


def _keep_main_clusters(points: np.ndarray, voxel_size: float, radius: float, min_fraction: float) -> np.ndarray:
    """Bool keep-flags: drop 3-D clusters (voxel graph, ``radius`` links) smaller than ``min_fraction`` of the largest.

    Removes flying pixels and blobs of a mask that spill onto something else; keeps e.g. a spray
    bottle's head even when its unseen neck separates it from the shoulder.
    """
    index, count = cell_index(points, voxel_size)
    sizes = np.bincount(index, minlength=count)
    centres = voxel_downsample(points, voxel_size)
    pairs = cKDTree(centres).query_pairs(radius, output_type="ndarray")
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(count, count))
    _, labels = connected_components(graph, directed=False)
    cluster_points = np.bincount(labels, weights=sizes)
    kept_clusters = cluster_points >= min_fraction * cluster_points.max()
    return kept_clusters[labels[index]]


def mask_to_points(
    mask: np.ndarray,
    depth: np.ndarray,
    intrinsics: np.ndarray,
    camera_pose: np.ndarray,
    erode_px: int = 1,
    max_depth_jump: float = 0.01,
    min_height: float = MIN_HEIGHT_ABOVE_TABLE,
    cluster_radius: float = 0.012,
    min_cluster_fraction: float = 0.2,
) -> np.ndarray:
    """World-frame points (N, 3) of the masked object; (0, 3) when nothing usable remains.

    Cleaning, in order: erode the mask by ``erode_px`` pixels (mask edges are the least reliable);
    drop invalid depth; drop pixels at a depth jump > ``max_depth_jump`` m to a masked neighbour;
    drop points within ``min_height`` of the table top (table seen through the mask); drop 3-D
    clusters smaller than ``min_cluster_fraction`` of the largest (flying pixels, spill-over).
    """
    if erode_px < 0:
        raise ValueError(f"erode_px must be >= 0, got {erode_px}")
    if max_depth_jump <= 0:
        raise ValueError(f"max_depth_jump must be > 0, got {max_depth_jump}")
    region, depth64, K, pose = validate_rgbd(mask, depth, intrinsics, camera_pose)
    if erode_px:
        region = cv2.erode(region.astype(np.uint8), np.ones((3, 3), np.uint8), iterations=erode_px).astype(bool)
    region &= valid_depth(depth64)
    region &= ~_depth_discontinuities(depth64, region, max_depth_jump)
    points = backproject(depth64, K, pose, region)
    points = points[points[:, 2] > TABLE_HEIGHT + min_height]
    if len(points) == 0:
        return points
    return points[_keep_main_clusters(points, cluster_radius / 2, cluster_radius, min_cluster_fraction)]


def scene_points(
    mask: np.ndarray | None,
    depth: np.ndarray,
    intrinsics: np.ndarray,
    camera_pose: np.ndarray,
    exclude_margin_px: int = 2,
    min_height: float = MIN_HEIGHT_ABOVE_TABLE,
) -> np.ndarray:
    """World points (N, 3) above the table that are NOT the target: the obstacles for collision checks.

    The target mask is dilated by ``exclude_margin_px`` first so the target's own edge pixels do
    not appear as an obstacle touching the fingers. ``mask=None`` returns every point above the table.
    """
    if exclude_margin_px < 0:
        raise ValueError(f"exclude_margin_px must be >= 0, got {exclude_margin_px}")
    target, depth64, K, pose = validate_rgbd(mask, depth, intrinsics, camera_pose)
    if mask is None:
        target = np.zeros_like(target)
    elif exclude_margin_px:
        kernel = np.ones((3, 3), np.uint8)
        target = cv2.dilate(target.astype(np.uint8), kernel, iterations=exclude_margin_px).astype(bool)
    return backproject(depth64, K, pose, valid_depth(depth64) & ~target, above_z=TABLE_HEIGHT + min_height)
