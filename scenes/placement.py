"""Collision-free 2-D layouts of object footprints inside the workspace rectangle."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from assets.object_asset import ObjectAsset

# Gaps tried in order: wide gaps leave room for the fingers, narrower ones make level 3 fit.
GAPS_M = (0.05, 0.04, 0.03, 0.02)
TRIES_PER_OBJECT = 400
# Footprints keep this far inside the workspace edges.
EDGE_MARGIN_M = 0.01


@dataclass(frozen=True)
class Footprint:
    """An object's rectangle on the table: centre (x, y), yaw about +z, half extents."""

    x: float
    y: float
    yaw: float
    half_x: float
    half_y: float

    def corners(self) -> np.ndarray:
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        local = np.array([[1, 1], [1, -1], [-1, -1], [-1, 1]]) * [self.half_x, self.half_y]
        return local @ np.array([[c, s], [-s, c]]) + [self.x, self.y]

    def axes(self) -> np.ndarray:
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        return np.array([[c, s], [-s, c]])


class LayoutError(RuntimeError):
    """No collision-free layout was found."""


def footprints_overlap(a: Footprint, b: Footprint, gap: float) -> bool:
    """Separating-axis test of two rectangles grown by ``gap / 2`` each."""
    corners_a, corners_b = a.corners(), b.corners()
    for axis in np.vstack([a.axes(), b.axes()]):
        pa, pb = corners_a @ axis, corners_b @ axis
        if pa.max() + gap <= pb.min() or pb.max() + gap <= pa.min():
            return False
    return True


def _inside(footprint: Footprint, x_range: tuple[float, float], y_range: tuple[float, float]) -> bool:
    corners = footprint.corners()
    return bool(
        corners[:, 0].min() >= x_range[0] + EDGE_MARGIN_M
        and corners[:, 0].max() <= x_range[1] - EDGE_MARGIN_M
        and corners[:, 1].min() >= y_range[0] + EDGE_MARGIN_M
        and corners[:, 1].max() <= y_range[1] - EDGE_MARGIN_M
    )


def sample_layout(
    objects: Sequence[ObjectAsset],
    rng: np.random.Generator,
    x_range: tuple[float, float],
    y_range: tuple[float, float],
) -> list[Footprint]:
    """Random yaw and position for every object, footprints disjoint by the widest gap that fits.

    Larger objects are placed first (they are the hard ones to fit); the result keeps the input
    order. Raises ``LayoutError`` when even the narrowest gap fails.
    """
    order = sorted(range(len(objects)), key=lambda i: -objects[i].size_cm[0] * objects[i].size_cm[1])
    for gap in GAPS_M:
        placed: dict[int, Footprint] = {}
        for index in order:
            asset = objects[index]
            half_x, half_y = asset.size_cm[0] / 200.0, asset.size_cm[1] / 200.0
            for _ in range(TRIES_PER_OBJECT):
                candidate = Footprint(
                    x=float(rng.uniform(*x_range)),
                    y=float(rng.uniform(*y_range)),
                    yaw=float(rng.uniform(-np.pi, np.pi)),
                    half_x=half_x,
                    half_y=half_y,
                )
                if _inside(candidate, x_range, y_range) and not any(
                    footprints_overlap(candidate, other, gap) for other in placed.values()
                ):
                    placed[index] = candidate
                    break
            else:
                break
        if len(placed) == len(objects):
            return [placed[i] for i in range(len(objects))]
    raise LayoutError(f"could not place {len(objects)} objects in x={x_range}, y={y_range}")


def yaw_quaternion(yaw: float) -> tuple[float, float, float, float]:
    """wxyz of a rotation by ``yaw`` about world +z."""
    return (float(np.cos(yaw / 2.0)), 0.0, 0.0, float(np.sin(yaw / 2.0)))
