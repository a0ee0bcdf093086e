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
    return bool(_overlaps_any(a.corners(), a.axes(), b.corners()[None], b.axes()[None], gap)[0])


def _overlaps_any(
    corners: np.ndarray, axes: np.ndarray, others_corners: np.ndarray, others_axes: np.ndarray, gap: float
) -> np.ndarray:
    """``footprints_overlap`` of one rectangle against P others at once: (P,) bool.

    corners (4, 2), axes (2, 2); others_corners (P, 4, 2), others_axes (P, 2, 2).
    """
    count = len(others_corners)
    test_axes = np.concatenate([np.broadcast_to(axes, (count, 2, 2)), others_axes], axis=1)  # (P, 4, 2)
    own = np.einsum("kc,pac->pak", corners, test_axes)  # (P, 4 axes, 4 corners)
    theirs = np.einsum("pkc,pac->pak", others_corners, test_axes)
    separated = (own.max(axis=2) + gap <= theirs.min(axis=2)) | (theirs.max(axis=2) + gap <= own.min(axis=2))
    return ~separated.any(axis=1)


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
        placed_corners = np.zeros((len(objects), 4, 2))
        placed_axes = np.zeros((len(objects), 2, 2))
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
                if not _inside(candidate, x_range, y_range):
                    continue
                corners = candidate.corners()
                if not placed or not _overlaps_any(corners, candidate.axes(), placed_corners[: len(placed)],
                                                   placed_axes[: len(placed)], gap).any():
                    placed_corners[len(placed)] = corners
                    placed_axes[len(placed)] = candidate.axes()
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
