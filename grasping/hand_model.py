"""A box model of the Panda hand (+ the last wrist link) for collision checks against column obstacles.

Geometry from MuJoCo Menagerie's ``hand.xml`` / ``panda.xml`` meshes, in the hand frame (origin at
the flange, +z towards the fingertips, +y the closing axis):

- palm (``hand.stl``):       x in [-0.032, 0.032], y in [-0.104, 0.100], z in [-0.026, 0.066]
- wrist (``link7.stl`` seen from the hand): x in [-0.044, 0.044], y in [-0.054, 0.088], z in [-0.055, 0]
- each finger (``finger_0.obj`` at z = 0.0584): x in [-0.0105, 0.0105], 0.024 thick along y from its
  inner face at +-width/2, z in [0.0584, 0.1123]
- TCP at z = 0.1034 (the point between the fingertip pads).

The palm and wrist boxes are made symmetric in y because the executor may turn the hand by 180 deg
about the approach axis (the gripper is symmetric) to respect joint limits.

Obstacles are vertical columns: a point seen from above at height z stands for everything below it
down to the table (a top-down camera cannot see under objects, and objects rest on the table).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

TCP_OFFSET = 0.1034  # hand z of the TCP: finger base 0.0584 + pad centre 0.0445 (the scene's TCP site too)
FINGER_BASE = 0.0584  # hand z where the fingers start
FINGERTIP = 0.1123  # hand z of the fingertip ends
FINGER_HALF_X = 0.0105
FINGER_THICKNESS = 0.024
PAD_LENGTH = 0.017  # fingertip pad extent along hand z, ending at the tip


@dataclass(frozen=True)
class Box:
    """An axis-aligned box in the hand frame."""

    name: str
    centre: np.ndarray  # (3,)
    half_extents: np.ndarray  # (3,)


def _box(name: str, low: tuple[float, float, float], high: tuple[float, float, float]) -> Box:
    low_array, high_array = np.asarray(low), np.asarray(high)
    return Box(name, (low_array + high_array) / 2, (high_array - low_array) / 2)


PALM = _box("palm", (-0.032, -0.104, -0.026), (0.032, 0.104, 0.066))
WRIST = _box("wrist", (-0.044, -0.088, -0.055), (0.044, 0.088, 0.0))


def finger_boxes(width: float) -> tuple[Box, Box]:
    """The two fingers opened to ``width`` (distance between their inner faces)."""
    half = width / 2
    return (
        _box("finger_left", (-FINGER_HALF_X, half, FINGER_BASE), (FINGER_HALF_X, half + FINGER_THICKNESS, FINGERTIP)),
        _box(
            "finger_right", (-FINGER_HALF_X, -half - FINGER_THICKNESS, FINGER_BASE), (FINGER_HALF_X, -half, FINGERTIP)
        ),
    )


def hand_boxes(width: float) -> tuple[Box, ...]:
    return (PALM, WRIST, *finger_boxes(width))


def hand_origin(tcp: np.ndarray, rotation: np.ndarray) -> np.ndarray:
    """World position of the hand origin (flange) for a TCP position and world-from-hand rotation."""
    return tcp - TCP_OFFSET * rotation[:, 2]


def box_corners_world(box: Box, origin: np.ndarray, rotation: np.ndarray) -> np.ndarray:
    """(8, 3) world corners of a hand-frame box."""
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=np.float64)
    local = box.centre + signs * box.half_extents
    return local @ rotation.T + origin


def columns_hit_box(
    columns: np.ndarray,
    box_centre: np.ndarray,
    half_extents: np.ndarray,
    rotation: np.ndarray,
    table_height: float,
    axes: tuple[int, ...] = (0, 1, 2),
) -> np.ndarray:
    """Which vertical columns intersect oriented boxes (exact segment-vs-box slab test), batched over boxes.

    columns: (M, 3) column tops; each column runs straight down to ``table_height``.
    box_centre: (C, 3) or (3,) world; half_extents: (3,); rotation: (C, 3, 3) or (3, 3) world-from-box.
    ``axes``: the box axes to test; leave out one along which the box is unbounded.
    Returns (C, M) bool, or (M,) for a single box.
    """
    single = np.ndim(box_centre) == 1
    centres = np.atleast_2d(box_centre)
    rotations = rotation[None] if single else rotation
    top = np.matmul(columns[None], rotations) - np.matmul(centres[:, None, :], rotations)  # (C, M, 3) box frame
    # The column runs from its top down along world -z; world z seen in box axes is row 2 of R.
    direction = (table_height - columns[:, 2])[None, :, None] * rotations[:, 2][:, None, :]
    t_low = np.zeros(top.shape[:2])
    t_high = np.ones(top.shape[:2])
    for axis in axes:
        d = direction[..., axis]
        p = top[..., axis]
        # A column parallel to this slab (d = 0) gets a tiny d instead: both crossings then land far
        # outside [0, 1] on the side that keeps (|p| <= h) or rejects (|p| > h) it, as the exact
        # parallel case would, without a second code path over the whole (C, M) array.
        inverse = 1.0 / np.where(np.abs(d) < 1e-12, 1e-12, d)
        t0 = (-half_extents[axis] - p) * inverse
        t1 = (half_extents[axis] - p) * inverse
        t_low = np.maximum(t_low, np.minimum(t0, t1))
        t_high = np.minimum(t_high, np.maximum(t0, t1))
    hits = t_low <= t_high
    return hits[0] if single else hits


def collision_free(
    tcp: np.ndarray,
    rotation: np.ndarray,
    width: np.ndarray,
    obstacles: np.ndarray,
    target: np.ndarray,
    table_height: float,
    table_clearance: float,
    margin: float,
) -> np.ndarray:
    """(C,) bool: which hand poses clear the table, the obstacle columns and the target, batched.

    tcp: (C, 3); rotation: (C, 3, 3) world-from-hand; width: (C,) openings. Every part, inflated by
    ``margin``, is checked against ``obstacles``; only palm and wrist against ``target`` (the
    fingers' width is chosen to clear it). Every part must stay ``table_clearance`` above the table.
    """
    origin = tcp - TCP_OFFSET * rotation[:, :, 2]
    free = np.ones(len(tcp), dtype=bool)
    left, right = finger_boxes(0.0)
    parts = [(PALM, 0.0, True), (WRIST, 0.0, True), (left, 1.0, False), (right, -1.0, False)]
    for box, width_sign, against_target in parts:
        centre_local = box.centre + np.outer(width_sign * width / 2, [0.0, 1.0, 0.0])  # (C, 3)
        centre = origin + np.einsum("cij,cj->ci", rotation, centre_local)
        lowest = centre[:, 2] - np.abs(rotation[:, 2, :]) @ box.half_extents
        free &= lowest >= table_height + table_clearance
        inflated = box.half_extents + margin
        idx = np.nonzero(free)[0]
        if idx.size == 0:
            break
        # Exact tests only for columns under this part's bounding box over all remaining poses.
        reach = np.abs(rotation[idx]) @ inflated  # (C, 3) world half-extents of each oriented part
        low, high = (centre[idx] - reach).min(axis=0), (centre[idx] + reach).max(axis=0)
        for columns in (obstacles, target) if against_target else (obstacles,):
            near = columns[
                np.all((columns[:, :2] >= low[:2]) & (columns[:, :2] <= high[:2]), axis=1) & (columns[:, 2] >= low[2])
            ]
            if len(near):
                hits = columns_hit_box(near, centre[idx], inflated, rotation[idx], table_height)
                free[idx[hits.any(axis=1)]] = False
                idx = np.nonzero(free)[0]
                if idx.size == 0:
                    break
    return free
