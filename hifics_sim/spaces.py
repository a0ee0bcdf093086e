"""Observation and action spaces of ``HiFiCS-Grasp-v0`` and the validation of actions."""

from __future__ import annotations

import string
from collections.abc import Mapping

import numpy as np
from gymnasium import spaces

from grounding.base import check_mask
from hifics_sim.robot import MAX_OPENING, TABLE_TOP_Z, WORKSPACE_X, WORKSPACE_Y

QUERY_CHARSET = string.ascii_letters + string.digits + " .,?!'-"
QUERY_MAX_LENGTH = 200
MAX_ROUNDS = 4  # the minimal query plus at most three added attributes
# Grasp TCP bounds: the object workspace grown by a margin a grasp of an edge object may need.
GRASP_MARGIN = 0.10
GRASP_LOW = np.array(
    [WORKSPACE_X[0] - GRASP_MARGIN, WORKSPACE_Y[0] - GRASP_MARGIN, TABLE_TOP_Z - 0.02, -1, -1, -1, -1, 0.0],
    dtype=np.float32,
)
GRASP_HIGH = np.array(
    [WORKSPACE_X[1] + GRASP_MARGIN, WORKSPACE_Y[1] + GRASP_MARGIN, TABLE_TOP_Z + 0.40, 1, 1, 1, 1, MAX_OPENING],
    dtype=np.float32,
)
GRASP_FIELDS = ("x", "y", "z", "qw", "qx", "qy", "qz", "width")


def _image_shape(views: int, *shape: int) -> tuple[int, ...]:
    return shape if views == 1 else (views, *shape)


def observation_space(width: int, height: int, views: int, view_queries: bool = False) -> spaces.Dict:
    """The env's observation space; ``view_queries``: each view has its own query (camera-frame positions)."""
    query = spaces.Text(max_length=QUERY_MAX_LENGTH, min_length=1, charset=QUERY_CHARSET)
    entries = {
        "rgb": spaces.Box(0, 255, _image_shape(views, height, width, 3), np.uint8),
        "depth": spaces.Box(0.0, np.inf, _image_shape(views, height, width), np.float32),
        "query": query,
        "intrinsics": spaces.Box(-np.inf, np.inf, _image_shape(views, 3, 3), np.float64),
        "camera_pose": spaces.Box(-np.inf, np.inf, _image_shape(views, 4, 4), np.float64),
        "phase": spaces.Discrete(2),
        "round": spaces.Discrete(MAX_ROUNDS),
    }
    if view_queries:
        entries["view_queries"] = spaces.Tuple([query] * views)
    return spaces.Dict(entries)


def action_space(width: int, height: int, views: int) -> spaces.Dict:
    return spaces.Dict(
        {
            "mask": spaces.Box(0, 1, _image_shape(views, height, width), np.uint8),
            "grasp": spaces.Box(GRASP_LOW, GRASP_HIGH, dtype=np.float32),
        }
    )


def validate_action(action: object, space: spaces.Dict) -> tuple[np.ndarray, np.ndarray]:
    """Check a whole action against ``space``; return (mask as bool, grasp as float64).

    Accepted: ``mask`` of the space's shape, bool or integers or floats holding only 0 and 1 (a
    probability map, NaN or inf are refused: ``grounding.base.check_mask``); ``grasp`` a float array
    of shape (8,), finite, inside the Box. Anything else raises ``ValueError`` naming the field and
    what was expected.
    """
    if not isinstance(action, Mapping):
        raise ValueError(f"action must be a dict with keys 'mask' and 'grasp', got {type(action).__name__}")
    missing = {"mask", "grasp"} - set(action)
    extra = set(action) - {"mask", "grasp"}
    if missing or extra:
        raise ValueError(
            f"action must have exactly the keys 'mask' and 'grasp' (missing {sorted(missing)}, extra {sorted(extra)})"
        )

    mask = check_mask(action["mask"], space["mask"].shape, "action['mask']")

    grasp_space = space["grasp"]
    grasp = np.asarray(action["grasp"])
    if grasp.shape != grasp_space.shape:
        raise ValueError(f"action['grasp'] must have shape (8,) = {GRASP_FIELDS}, got {grasp.shape}")
    if not np.issubdtype(grasp.dtype, np.floating):
        raise ValueError(f"action['grasp'] must be a float array, got dtype {grasp.dtype}")
    grasp = grasp.astype(np.float64)
    for index, name in enumerate(GRASP_FIELDS):
        value = grasp[index]
        if not np.isfinite(value):
            raise ValueError(f"action['grasp'] field {name} must be finite, got {value}")
        low, high = float(grasp_space.low[index]), float(grasp_space.high[index])
        # float32 bounds: allow their rounding error
        if value < low - 1e-6 or value > high + 1e-6:
            raise ValueError(f"action['grasp'] field {name} must be in [{low:.3f}, {high:.3f}], got {value:.4f}")
    return mask, grasp
