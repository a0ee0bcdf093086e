"""Texture coordinates for the visual meshes, and the OBJ writer.

Coordinates are per face corner (OBJ ``f v/vt``), so a corner on a seam or a pole gets the value
that suits its own triangle:
- ``cylindrical`` (cans, bottles): u = angle about the part's vertical axis, v = height;
- ``spherical`` (fruit): u = angle about the vertical axis, v = polar angle from the part's centre;
- ``box`` (containers, boxes, lids): each face is mapped flat along its dominant normal axis, so
  every side of a box shows the whole label the right way round when seen from outside.
u grows counter-clockwise seen from above, which reads left to right seen from outside.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import trimesh

PROJECTIONS = ("cylindrical", "spherical", "box")
CM = 0.01  # meshes are modelled in centimetres and written in metres
POSITION_DECIMALS = 5  # 10 micrometres
UV_DECIMALS = 4  # well below a texel of a 256-pixel texture


def _angle_u(points: np.ndarray, centre: np.ndarray) -> np.ndarray:
    d = points - centre
    return np.mod(np.arctan2(d[..., 1], d[..., 0]) / (2 * math.pi), 1.0)


def _fix_seam_and_poles(u: np.ndarray, on_axis: np.ndarray) -> np.ndarray:
    """Per-face corner u (F, 3): a triangle across the u = 0/1 seam gets its small values raised by
    1 (textures repeat), so it spans a sliver of the texture, not all of it; corners on the axis,
    where the angle is undefined, take the mean of their triangle's other corners."""
    u = u.copy()
    defined = ~on_axis
    for face in range(len(u)):
        values = u[face, defined[face]]
        if values.size and values.max() - values.min() > 0.5:
            u[face, defined[face] & (u[face] < 0.5)] += 1.0
        if not defined[face].all():
            u[face, on_axis[face]] = u[face, defined[face]].mean() if defined[face].any() else 0.5
    return u


def _angular(vertices: np.ndarray, faces: np.ndarray, spherical: bool) -> np.ndarray:
    lower, upper = vertices.min(0), vertices.max(0)
    centre = (lower + upper) / 2
    corners = vertices[faces]  # (F, 3, 3)
    radial = np.linalg.norm(corners[..., :2] - centre[:2], axis=-1)
    on_axis = radial < 1e-6 * max(float(np.max(upper - lower)), 1e-9)
    u = _fix_seam_and_poles(_angle_u(corners, centre), on_axis)
    if spherical:
        d = corners - centre
        polar = np.arccos(np.clip(d[..., 2] / np.maximum(np.linalg.norm(d, axis=-1), 1e-12), -1.0, 1.0))
        v = 1.0 - polar / math.pi
    else:
        v = (corners[..., 2] - lower[2]) / max(upper[2] - lower[2], 1e-9)
    return np.stack([u, v], axis=-1)


def _box(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    lower, upper = vertices.min(0), vertices.max(0)
    unit = (vertices - lower) / np.maximum(upper - lower, 1e-9)  # (V, 3) in [0, 1]
    corners = unit[faces]  # (F, 3, 3)
    normals = np.cross(vertices[faces[:, 1]] - vertices[faces[:, 0]], vertices[faces[:, 2]] - vertices[faces[:, 0]])
    axis = np.argmax(np.abs(normals), axis=1)
    positive = normals[np.arange(len(faces)), axis] > 0
    x, y, z = corners[..., 0], corners[..., 1], corners[..., 2]
    # Right-hand direction of a viewer outside each face, so that text is not mirrored.
    u = np.where(
        (axis == 0)[:, None],
        np.where(positive[:, None], y, 1 - y),
        np.where((axis == 1)[:, None], np.where(positive[:, None], 1 - x, x), np.where(positive[:, None], x, 1 - x)),
    )
    v = np.where((axis == 2)[:, None], y, z)
    return np.stack([u, v], axis=-1)


def texcoords(mesh: trimesh.Trimesh, projection: str) -> np.ndarray:
    """Per-corner texture coordinates (F, 3, 2) of ``mesh`` under ``projection``."""
    vertices, faces = np.asarray(mesh.vertices, float), np.asarray(mesh.faces)
    if projection == "box":
        return _box(vertices, faces)
    if projection in ("cylindrical", "spherical"):
        return _angular(vertices, faces, spherical=projection == "spherical")
    raise ValueError(f"projection must be one of {PROJECTIONS}, got {projection!r}")


def write_obj(path: Path, mesh: trimesh.Trimesh, uv: np.ndarray | None = None) -> None:
    """Plain OBJ in metres at 10 micrometre resolution (small files, identical bytes on every run),
    with per-corner texture coordinates ``uv`` (F, 3, 2) when given."""
    # Snap to the written resolution first and merge what coincides, so the file stays watertight.
    positions, index = np.unique(
        np.round(np.asarray(mesh.vertices) * CM, POSITION_DECIMALS), axis=0, return_inverse=True
    )
    faces = index.reshape(-1)[np.asarray(mesh.faces)]
    area = np.linalg.norm(
        np.cross(positions[faces[:, 1]] - positions[faces[:, 0]], positions[faces[:, 2]] - positions[faces[:, 0]]),
        axis=1,
    )
    keep = (faces[:, 0] != faces[:, 1]) & (faces[:, 1] != faces[:, 2]) & (faces[:, 0] != faces[:, 2]) & (area > 1e-14)
    faces = faces[keep]
    used, faces = np.unique(faces, return_inverse=True)
    positions, faces = positions[used], faces.reshape(-1, 3)
    lines = [f"v {x:.5f} {y:.5f} {z:.5f}" for x, y, z in positions]
    if uv is None:
        lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in faces]
    else:
        coords, uv_index = np.unique(np.round(uv[keep].reshape(-1, 2), UV_DECIMALS), axis=0, return_inverse=True)
        uv_faces = uv_index.reshape(-1, 3)
        lines += [f"vt {s:.4f} {t:.4f}" for s, t in coords]
        lines += [
            f"f {a + 1}/{ta + 1} {b + 1}/{tb + 1} {c + 1}/{tc + 1}"
            for (a, b, c), (ta, tb, tc) in zip(faces, uv_faces, strict=True)
        ]
    path.write_text("\n".join(lines) + "\n")
