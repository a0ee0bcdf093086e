"""Collision-free 2-D layouts of object footprints inside the workspace rectangle."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from assets.object_asset import ObjectAsset

# Gaps tried in order: wide gaps leave room for the fingers, narrower ones make level 3 fit.
GAPS_M = (0.05, 0.04, 0.03, 0.02)
TRIES_PER_OBJECT = 400
TRY_BATCH = 32  # tries tested per vectorised batch
# Footprints keep this far inside the workspace edges.
EDGE_MARGIN_M = 0.01


@dataclass(frozen=True)
class ClutterLayout:
    """How tightly a scene packs its objects (the ``clutter`` condition).

    ``area``: the fraction of the workspace's width and depth used, centred on the workspace;
    ``gaps``: the minimum gaps between footprints tried in order, widest first (metres).
    """

    area: float
    gaps: tuple[float, ...]


CLUTTER_LAYOUTS = {
    # Wide gaps first; a crowded level 3 falls back to the default gaps rather than failing.
    "sparse": ClutterLayout(area=1.0, gaps=(0.10, 0.08, 0.06, *GAPS_M)),
    "default": ClutterLayout(area=1.0, gaps=GAPS_M),
    # Footprints may touch, packed into the middle of the table: tall objects lean over their
    # neighbours in perspective and occlude them in part (the visibility limits still hold). 85 % of
    # the workspace: at 70 % fifteen level-3 footprints did not fit in 47 of 48 draws (measured).
    "dense": ClutterLayout(area=0.85, gaps=(0.0,)),
}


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
    return bool(_overlap_matrix(a.corners()[None], a.axes()[None], b.corners()[None], b.axes()[None], gap)[0, 0])


def _overlap_matrix(
    corners: np.ndarray, axes: np.ndarray, others_corners: np.ndarray, others_axes: np.ndarray, gap: float
) -> np.ndarray:
    """``footprints_overlap`` of F rectangles against P others: (F, P) bool.

    corners (F, 4, 2), axes (F, 2, 2); others_corners (P, 4, 2), others_axes (P, 2, 2).
    """
    count, other_count = len(corners), len(others_corners)
    test_axes = np.concatenate(
        [
            np.broadcast_to(axes[:, None], (count, other_count, 2, 2)),
            np.broadcast_to(others_axes[None], (count, other_count, 2, 2)),
        ],
        axis=2,
    )  # (F, P, 4 axes, 2)
    own = np.einsum("fkc,fpac->fpak", corners, test_axes)  # (F, P, 4 axes, 4 corners)
    theirs = np.einsum("pkc,fpac->fpak", others_corners, test_axes)
    separated = (own.max(axis=3) + gap <= theirs.min(axis=3)) | (theirs.max(axis=3) + gap <= own.min(axis=3))
    return ~separated.any(axis=2)


def _rectangles(xy: np.ndarray, yaw: np.ndarray, half_x: float, half_y: float) -> tuple[np.ndarray, np.ndarray]:
    """Corners (B, 4, 2) and axes (B, 2, 2) of B rectangles; ``Footprint.corners``/``axes`` batched."""
    c, s = np.cos(yaw), np.sin(yaw)
    axes = np.stack([np.stack([c, s], axis=1), np.stack([-s, c], axis=1)], axis=1)
    local = np.array([[1, 1], [1, -1], [-1, -1], [-1, 1]]) * [half_x, half_y]
    return np.einsum("kc,bcd->bkd", local, axes) + xy[:, None, :], axes


def _inside(corners: np.ndarray, x_range: tuple[float, float], y_range: tuple[float, float]) -> np.ndarray:
    """(B,) bool: which of B rectangles' corners (B, 4, 2) keep ``EDGE_MARGIN_M`` inside the ranges."""
    return (
        (corners[:, :, 0].min(axis=1) >= x_range[0] + EDGE_MARGIN_M)
        & (corners[:, :, 0].max(axis=1) <= x_range[1] - EDGE_MARGIN_M)
        & (corners[:, :, 1].min(axis=1) >= y_range[0] + EDGE_MARGIN_M)
        & (corners[:, :, 1].max(axis=1) <= y_range[1] - EDGE_MARGIN_M)
    )


def _first_free_try(
    rng: np.random.Generator,
    tries: int,
    half_extents: tuple[float, float],
    x_range: tuple[float, float],
    y_range: tuple[float, float],
    placed_corners: np.ndarray,
    placed_axes: np.ndarray,
    gap: float,
) -> Footprint | None:
    """The first of ``tries`` random poses that fits, or None; draws from ``rng`` exactly as a loop
    of ``rng.uniform(x), rng.uniform(y), rng.uniform(yaw)`` tries stopping at the first fit would.

    Tries are tested in batches; the generator is then rewound to just after the winning try, so
    layouts do not depend on the batch size.
    """
    low = np.array([x_range[0], y_range[0], -np.pi])
    high = np.array([x_range[1], y_range[1], np.pi])
    done = 0
    while done < tries:
        batch = min(TRY_BATCH, tries - done)
        state = rng.bit_generator.state
        draws = low + (high - low) * rng.random((batch, 3))  # how Generator.uniform maps its doubles
        corners, axes = _rectangles(draws[:, :2], draws[:, 2], *half_extents)
        fits = np.flatnonzero(_inside(corners, x_range, y_range))
        if len(placed_corners) and len(fits):
            fits = fits[~_overlap_matrix(corners[fits], axes[fits], placed_corners, placed_axes, gap).any(axis=1)]
        if len(fits):
            k = fits[0]
            rng.bit_generator.state = state
            rng.random(3 * (k + 1))
            x, y, yaw = draws[k]
            return Footprint(float(x), float(y), float(yaw), *half_extents)
        done += batch
    return None


def sample_layout(
    objects: Sequence[ObjectAsset],
    rng: np.random.Generator,
    x_range: tuple[float, float],
    y_range: tuple[float, float],
    gaps: Sequence[float] = GAPS_M,
) -> list[Footprint]:
    """Random yaw and position for every object, footprints disjoint by the widest of ``gaps`` that fits.

    Larger objects are placed first (they are the hard ones to fit); the result keeps the input
    order. Raises ``LayoutError`` when even the narrowest gap fails.
    """
    order = sorted(range(len(objects)), key=lambda i: -objects[i].size_cm[0] * objects[i].size_cm[1])
    for gap in gaps:
        placed: dict[int, Footprint] = {}
        placed_corners = np.zeros((len(objects), 4, 2))
        placed_axes = np.zeros((len(objects), 2, 2))
        for index in order:
            half_extents = (objects[index].size_cm[0] / 200.0, objects[index].size_cm[1] / 200.0)
            count = len(placed)
            footprint = _first_free_try(
                rng, TRIES_PER_OBJECT, half_extents, x_range, y_range,
                placed_corners[:count], placed_axes[:count], gap,
            )  # fmt: skip
            if footprint is None:
                break
            placed_corners[count], placed_axes[count] = footprint.corners(), footprint.axes()
            placed[index] = footprint
        if len(placed) == len(objects):
            return [placed[i] for i in range(len(objects))]
    raise LayoutError(f"could not place {len(objects)} objects in x={x_range}, y={y_range}")


def yaw_quaternion(yaw: float) -> tuple[float, float, float, float]:
    """wxyz of a rotation by ``yaw`` about world +z."""
    return (float(np.cos(yaw / 2.0)), 0.0, 0.0, float(np.sin(yaw / 2.0)))
