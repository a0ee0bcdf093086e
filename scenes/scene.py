"""The records of one sampled scene: its objects, the target, and the target's referring queries."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from assets.object_asset import ObjectAsset


@dataclass(frozen=True)
class Query:
    """One referring query for the target.

    ``attributes`` maps attribute names (``category`` or ``name``, then ``color``, ``size``,
    ``position``, ``shape``) to the values as they appear in ``text``; ``count`` is the paper's A,
    the number of attributes with the object noun counting as one.
    """

    text: str
    attributes: dict[str, str]
    count: int


@dataclass
class SceneObject:
    """One placed object: its asset, its world pose, and its attribute values (see ``scenes.attributes``)."""

    asset: ObjectAsset
    position: tuple[float, float, float]  # world frame, metres
    quaternion: tuple[float, float, float, float]  # wxyz, world from object
    attributes: dict[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.position = _finite_tuple("position", self.position, 3)
        self.quaternion = _finite_tuple("quaternion", self.quaternion, 4)
        if math.hypot(*self.quaternion) < 1e-9:
            raise ValueError(f"quaternion must be non-zero (wxyz), got {self.quaternion}")

    @property
    def pose(self) -> np.ndarray:
        """The 7-vector (x, y, z, qw, qx, qy, qz)."""
        return np.array(self.position + self.quaternion, dtype=np.float64)


@dataclass
class Scene:
    """A level-``level`` scene sampled from ``seed``; ``target`` indexes ``objects``."""

    objects: list[SceneObject]
    target: int
    level: int
    seed: int
    ladder: list[Query] | None = None

    def __post_init__(self) -> None:
        if not self.objects:
            raise ValueError("objects must be a non-empty list of SceneObject")
        if not 0 <= self.target < len(self.objects):
            raise ValueError(f"target must index objects (0..{len(self.objects) - 1}), got {self.target}")
        if self.seed < 0:
            raise ValueError(f"seed must be a non-negative int, got {self.seed}")
        if self.level < 1:
            raise ValueError(f"level must be >= 1, got {self.level}")


def _finite_tuple(name: str, values, length: int) -> tuple[float, ...]:
    array = np.asarray(values, dtype=np.float64)
    if array.shape != (length,) or not np.all(np.isfinite(array)):
        raise ValueError(f"{name} must be {length} finite floats, got {values!r}")
    return tuple(float(v) for v in array)
