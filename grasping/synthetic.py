"""Analytic RGB-D of boxes, upright cylinders and spheres on the table, seen by a pinhole camera.

Exact ray casting, no renderer: the tests, the speed benchmark and anyone checking a custom
``GraspPlanner`` get depth whose true surfaces are known. Conventions match the env: OpenCV camera
axes, planar depth in metres (0 where nothing is hit), table top at z = 0 (the table is infinite).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Shape:
    """A primitive resting on the table. ``kind``: "box" (size = x, y, z extents, rotated by ``yaw``),
    "cylinder" (size = diameter, diameter, height), "sphere" (size = diameter x 3)."""

    kind: str
    centre_xy: tuple[float, float]
    size: tuple[float, float, float]
    yaw: float = 0.0
    colour: tuple[int, int, int] = (200, 60, 60)
    category: str = ""

    def __post_init__(self) -> None:
        if self.kind not in ("box", "cylinder", "sphere"):
            raise ValueError(f"kind must be 'box', 'cylinder' or 'sphere', got {self.kind!r}")
        if min(self.size) <= 0:
            raise ValueError(f"size must be positive, got {self.size}")


@dataclass(frozen=True)
class SyntheticView:
    rgb: np.ndarray  # (H, W, 3) uint8
    depth: np.ndarray  # (H, W) float32 planar z, 0 = no hit
    labels: np.ndarray  # (H, W) int32: shape index, -1 = table
    intrinsics: np.ndarray  # (3, 3)
    camera_pose: np.ndarray  # (4, 4) world-from-camera

    def mask(self, index: int) -> np.ndarray:
        return (self.labels == index).astype(np.uint8)


def top_down_camera(
    target_xy: tuple[float, float] = (0.485, 0.0),
    height: float = 0.5,
    width: int = 640,
    rows: int = 480,
    fovy_deg: float = 58.0,
) -> tuple[np.ndarray, np.ndarray]:
    """(K, world-from-camera pose) of a camera ``height`` m above ``target_xy`` looking straight down.

    Image right = world -y, image down = world -x (the robot's view: far objects at the top).
    """
    fy = 0.5 * rows / np.tan(np.deg2rad(fovy_deg) / 2)
    K = np.array([[fy, 0.0, (width - 1) / 2], [0.0, fy, (rows - 1) / 2], [0.0, 0.0, 1.0]])
    pose = np.eye(4)
    pose[:3, :3] = np.array([[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
    pose[:3, 3] = [target_xy[0], target_xy[1], height]
    return K, pose


def _hit_box(shape: Shape, origin: np.ndarray, directions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    c, s = np.cos(shape.yaw), np.sin(shape.yaw)
    to_local = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
    half = np.asarray(shape.size) / 2
    centre = np.array([*shape.centre_xy, half[2]])
    o = to_local @ (origin - centre)
    d = directions @ to_local.T
    with np.errstate(divide="ignore", invalid="ignore"):
        t0, t1 = (-half - o) / d, (half - o) / d
    near, far = np.minimum(t0, t1), np.maximum(t0, t1)
    t_in, t_out = near.max(axis=1), far.min(axis=1)
    hit = (t_in <= t_out) & (t_in > 0)
    face = near.argmax(axis=1)
    local_normal = np.zeros_like(d)
    local_normal[np.arange(len(d)), face] = -np.sign(d[np.arange(len(d)), face])
    return np.where(hit, t_in, np.inf), local_normal @ to_local


def _hit_cylinder(shape: Shape, origin: np.ndarray, directions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    radius, height = shape.size[0] / 2, shape.size[2]
    o = origin - np.array([*shape.centre_xy, 0.0])
    d = directions
    a = d[:, 0] ** 2 + d[:, 1] ** 2
    b = 2 * (o[0] * d[:, 0] + o[1] * d[:, 1])
    disc = b * b - 4 * a * (o[0] ** 2 + o[1] ** 2 - radius**2)
    with np.errstate(divide="ignore", invalid="ignore"):
        t_side = (-b - np.sqrt(disc)) / (2 * a)
        t_cap = (height - o[2]) / d[:, 2]
    z_side = o[2] + t_side * d[:, 2]
    side_ok = (disc >= 0) & (t_side > 0) & (z_side >= 0) & (z_side <= height)
    cap_point = o[None, :2] + t_cap[:, None] * d[:, :2]
    cap_ok = (t_cap > 0) & (np.sum(cap_point**2, axis=1) <= radius**2)
    t_side, t_cap = np.where(side_ok, t_side, np.inf), np.where(cap_ok, t_cap, np.inf)
    t = np.minimum(t_side, t_cap)
    point = o + t[:, None] * d
    normal = np.where(
        (t_cap <= t_side)[:, None], [0.0, 0.0, 1.0], np.column_stack([point[:, :2] / radius, np.zeros(len(d))])
    )
    return t, np.nan_to_num(normal)


def _hit_sphere(shape: Shape, origin: np.ndarray, directions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    radius = shape.size[0] / 2
    o = origin - np.array([*shape.centre_xy, radius])
    b = 2 * directions @ o
    a = np.sum(directions**2, axis=1)
    disc = b * b - 4 * a * (o @ o - radius**2)
    with np.errstate(invalid="ignore"):
        t = (-b - np.sqrt(disc)) / (2 * a)
    t = np.where((disc >= 0) & (t > 0), t, np.inf)
    normal = np.nan_to_num((o + t[:, None] * directions) / radius)
    return t, normal


_HITTERS = {"box": _hit_box, "cylinder": _hit_cylinder, "sphere": _hit_sphere}


def render(
    shapes: list[Shape] | tuple[Shape, ...],
    intrinsics: np.ndarray,
    camera_pose: np.ndarray,
    size: tuple[int, int] = (480, 640),
) -> SyntheticView:
    """Ray-cast the shapes and the table; ``size`` = (rows, columns)."""
    rows, cols = size
    v, u = np.mgrid[0:rows, 0:cols]
    pixels = np.stack([u.ravel(), v.ravel(), np.ones(u.size)]).astype(np.float64)
    camera_rays = np.linalg.solve(intrinsics, pixels).T  # z = 1: the ray parameter IS planar depth
    directions = camera_rays @ camera_pose[:3, :3].T
    origin = camera_pose[:3, 3]
    with np.errstate(divide="ignore"):
        best = np.where(directions[:, 2] < 0, -origin[2] / directions[:, 2], np.inf)
    labels = np.full(u.size, -1, dtype=np.int32)
    normals = np.tile([0.0, 0.0, 1.0], (u.size, 1))
    colours = np.tile(np.array([150.0, 140.0, 120.0]), (u.size, 1))
    unit = directions / np.linalg.norm(directions, axis=1, keepdims=True)
    for index, shape in enumerate(shapes):
        # Only rays passing the shape's bounding sphere need the exact test.
        centre = np.array([*shape.centre_xy, shape.size[2] / 2])
        to_centre = centre - origin
        miss = np.linalg.norm(np.cross(unit, to_centre), axis=1)
        rays = np.nonzero(miss <= np.linalg.norm(shape.size) / 2 + 1e-6)[0]
        t, normal = _HITTERS[shape.kind](shape, origin, directions[rays])
        closer = t < best[rays]
        chosen = rays[closer]
        best[chosen], labels[chosen], normals[chosen] = t[closer], index, normal[closer]
        colours[chosen] = shape.colour
    light = np.array([0.3, -0.2, 0.93]) / np.linalg.norm([0.3, -0.2, 0.93])
    shade = 0.45 + 0.55 * np.clip(normals @ light, 0, 1)
    rgb = np.clip(colours * shade[:, None], 0, 255).astype(np.uint8).reshape(rows, cols, 3)
    depth = np.where(np.isfinite(best), best, 0.0).astype(np.float32).reshape(rows, cols)
    return SyntheticView(rgb, depth, labels.reshape(rows, cols), intrinsics, camera_pose)


def surface_distance(shape: Shape, points: np.ndarray) -> np.ndarray:
    """Unsigned distance (N,) from points to the shape's surface (exact for all three kinds)."""
    local = points - np.array([*shape.centre_xy, 0.0])
    if shape.kind == "box":
        c, s = np.cos(shape.yaw), np.sin(shape.yaw)
        local = local @ np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]]).T
        half = np.asarray(shape.size) / 2
        q = np.abs(local - [0.0, 0.0, half[2]]) - half
        outside = np.linalg.norm(np.maximum(q, 0), axis=1)
        return np.abs(outside + np.minimum(q.max(axis=1), 0))
    if shape.kind == "cylinder":
        radius, height = shape.size[0] / 2, shape.size[2]
        q = np.column_stack(
            [np.linalg.norm(local[:, :2], axis=1) - radius, np.abs(local[:, 2] - height / 2) - height / 2]
        )
        return np.abs(np.linalg.norm(np.maximum(q, 0), axis=1) + np.minimum(q.max(axis=1), 0))
    radius = shape.size[0] / 2
    return np.abs(np.linalg.norm(local - [0.0, 0.0, radius], axis=1) - radius)


def _random_shape(category: str, xy: tuple[float, float], rng: np.random.Generator) -> Shape:
    """A primitive with the catalog's sizes for ``category`` (fruit, soda can, food container, ...)."""
    colour = tuple(int(c) for c in rng.integers(40, 230, size=3))
    yaw = float(rng.uniform(-np.pi, np.pi))
    if category == "fruit":
        diameter = float(rng.uniform(0.065, 0.08))
        return Shape("sphere", xy, (diameter,) * 3, 0.0, colour, category)
    if category == "soda can":
        return Shape("cylinder", xy, (0.066, 0.066, 0.122), 0.0, colour, category)
    if category == "food container":
        size = (0.076, float(rng.uniform(0.09, 0.15)), float(rng.uniform(0.05, 0.08)))
        return Shape("box", xy, size, yaw, colour, category)
    if category == "spray bottle":
        return Shape("cylinder", xy, (0.053, 0.053, 0.20), 0.0, colour, category)
    if category == "hardware":
        size = (float(rng.uniform(0.03, 0.05)), float(rng.uniform(0.03, 0.06)), float(rng.uniform(0.025, 0.05)))
        return Shape("box", xy, size, yaw, colour, category)
    raise ValueError(f"category must be one of {TABLETOP_CATEGORIES}, got {category!r}")


TABLETOP_CATEGORIES = ("fruit", "soda can", "food container", "spray bottle", "hardware")


def footprint_distance(shape: Shape, xy: np.ndarray) -> np.ndarray:
    """Signed 2-D distance (N,) from points to the shape's footprint on the table (negative inside)."""
    local = xy - np.asarray(shape.centre_xy)
    if shape.kind != "box":
        return np.linalg.norm(local, axis=1) - shape.size[0] / 2
    c, s = np.cos(shape.yaw), np.sin(shape.yaw)
    q = np.abs(local @ np.array([[c, -s], [s, c]])) - np.asarray(shape.size[:2]) / 2
    return np.linalg.norm(np.maximum(q, 0), axis=1) + np.minimum(q.max(axis=1), 0)


def _footprint_outline(shape: Shape, count: int = 48) -> np.ndarray:
    angles = np.linspace(0, 2 * np.pi, count, endpoint=False)
    directions = np.column_stack([np.cos(angles), np.sin(angles)])
    if shape.kind != "box":
        return np.asarray(shape.centre_xy) + directions * shape.size[0] / 2
    # Push circle points onto the rectangle along the rays from its centre.
    c, s = np.cos(shape.yaw), np.sin(shape.yaw)
    half = np.asarray(shape.size[:2]) / 2
    scale = 1 / np.max(np.abs(directions) / half, axis=1)
    local = directions * scale[:, None]
    return np.asarray(shape.centre_xy) + local @ np.array([[c, s], [-s, c]])


def tabletop_scene(level: int, rng: np.random.Generator, gap: float = 0.02) -> list[Shape]:
    """``level`` objects of each category at random places at least ``gap`` apart (footprints) in the
    workspace x in [0.26, 0.71], y in [-0.30, 0.30]; a stand-in for the env's level 1-3 scenes."""
    if level not in (1, 2, 3):
        raise ValueError(f"level must be 1, 2 or 3, got {level}")
    shapes: list[Shape] = []
    for category in TABLETOP_CATEGORIES * level:
        for _ in range(2000):
            shape = _random_shape(category, (float(rng.uniform(0.3, 0.67)), float(rng.uniform(-0.26, 0.26))), rng)
            outline = _footprint_outline(shape)
            if all(
                footprint_distance(other, outline).min() >= gap
                and footprint_distance(shape, _footprint_outline(other)).min() >= gap
                for other in shapes
            ):
                shapes.append(shape)
                break
        else:
            raise RuntimeError(f"could not place a {category} {gap} m clear of {len(shapes)} objects")
    return shapes
