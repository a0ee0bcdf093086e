"""The grasp the planner hands to the env: a Panda hand pose at the TCP plus an opening width.

Hand frame (the project's grasp convention): +z is the approach direction (palm -> fingertips, into
the object), +y is the finger closing axis, +x = y x z. ``position`` is the TCP, the point midway
between the fingertip pads, in the world frame (the Panda base frame, table top at z = 0).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from assets.panda import PANDA_MAX_OPENING_M

MAX_WIDTH = PANDA_MAX_OPENING_M  # the widest opening a grasp may ask for, metres
PREGRASP_DISTANCE = 0.10  # m: the executor starts each approach this far back along the approach axis
# A quaternion further than this from unit norm is a caller bug, not rounding noise.
_QUATERNION_NORM_TOLERANCE = 1e-3


def _finite_vector(value: object, length: int, name: str) -> np.ndarray:
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as error:
        raise ValueError(f"{name} must be a numeric vector of length {length}") from error
    if array.shape != (length,):
        raise ValueError(f"{name} must have shape ({length},), got {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} must be finite, got {array.tolist()}")
    return array


def _finite_scalar(value: object, name: str) -> float:
    try:
        scalar = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError) as error:
        raise ValueError(f"{name} must be a real number, got {value!r}") from error
    if not np.isfinite(scalar):
        raise ValueError(f"{name} must be finite, got {scalar}")
    return scalar


def matrix_from_quaternion(quaternion: np.ndarray) -> np.ndarray:
    """Rotation matrix of a unit quaternion (w, x, y, z)."""
    w, x, y, z = quaternion
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def quaternion_from_matrix(rotation: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) with w >= 0 of a rotation matrix (Shepperd's method)."""
    m = np.asarray(rotation, dtype=np.float64)
    trace = m[0, 0] + m[1, 1] + m[2, 2]
    if trace > 0:
        s = 2.0 * np.sqrt(trace + 1.0)
        q = np.array([0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s])
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * np.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = np.array([(m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s])
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * np.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = np.array([(m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s])
    else:
        s = 2.0 * np.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = np.array([(m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s])
    q /= np.linalg.norm(q)
    return q if q[0] >= 0 else -q


@dataclass(frozen=True, eq=False)
class GraspPose:
    """A validated 6-DoF grasp: TCP position, hand orientation, opening width and a planner score.

    Construction validates every field and raises ``ValueError`` naming the bad one: ``position``
    (3,) finite; ``quaternion`` (4,) finite wxyz with unit norm (to 1e-3; stored renormalised);
    ``width`` finite in [0, ``MAX_WIDTH``] m; ``score`` finite (higher is better, planner-specific scale).
    """

    position: np.ndarray
    quaternion: np.ndarray
    width: float
    score: float = 0.0
    rotation: np.ndarray = field(init=False, repr=False)  # (3, 3) world-from-hand

    def __post_init__(self) -> None:
        position = _finite_vector(self.position, 3, "position")
        quaternion = _finite_vector(self.quaternion, 4, "quaternion")
        norm = float(np.linalg.norm(quaternion))
        if abs(norm - 1.0) > _QUATERNION_NORM_TOLERANCE:
            raise ValueError(f"quaternion must be a unit quaternion (w, x, y, z), got norm {norm:.6f}")
        quaternion = quaternion / norm
        width = _finite_scalar(self.width, "width")
        if not 0.0 <= width <= MAX_WIDTH:
            raise ValueError(f"width must be in [0, {MAX_WIDTH}] m, got {width}")
        score = _finite_scalar(self.score, "score")
        rotation = matrix_from_quaternion(quaternion)
        for array in (position, quaternion, rotation):
            array.setflags(write=False)
        object.__setattr__(self, "position", position)
        object.__setattr__(self, "quaternion", quaternion)
        object.__setattr__(self, "width", width)
        object.__setattr__(self, "score", score)
        object.__setattr__(self, "rotation", rotation)

    @classmethod
    def from_rotation(cls, position: np.ndarray, rotation: np.ndarray, width: float, score: float = 0.0) -> GraspPose:
        """Build from a world-from-hand rotation matrix (columns: hand x, y, z in the world)."""
        matrix = np.asarray(rotation, dtype=np.float64)
        if matrix.shape != (3, 3) or not np.all(np.isfinite(matrix)):
            raise ValueError(f"rotation must be a finite (3, 3) matrix, got shape {matrix.shape}")
        if not np.allclose(matrix.T @ matrix, np.eye(3), atol=1e-6) or np.linalg.det(matrix) < 0:
            raise ValueError("rotation must be a proper rotation matrix (orthonormal, det +1)")
        return cls(position, quaternion_from_matrix(matrix), width, score)

    @classmethod
    def from_action(cls, action: np.ndarray, score: float = 0.0) -> GraspPose:
        """Parse the env's 8-vector (x, y, z, qw, qx, qy, qz, width); raises ValueError naming the bad field."""
        vector = np.asarray(action, dtype=np.float64)
        if vector.shape != (8,):
            raise ValueError(f"grasp action must have shape (8,) = xyz, wxyz, width; got {vector.shape}")
        return cls(vector[:3], vector[3:7], float(vector[7]), score)

    def to_action(self) -> np.ndarray:
        """The env's grasp action: (8,) float64 = TCP xyz, quaternion wxyz, width."""
        return np.concatenate([self.position, self.quaternion, [self.width]])

    @property
    def approach(self) -> np.ndarray:
        """Hand +z in the world: the direction the fingers move into the object."""
        return self.rotation[:, 2].copy()

    @property
    def finger_axis(self) -> np.ndarray:
        """Hand +y in the world: the closing axis."""
        return self.rotation[:, 1].copy()
