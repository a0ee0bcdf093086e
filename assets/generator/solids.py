"""Solid modelling helpers (manifold3d, centimetres) and the convex decomposition of collision solids."""

from __future__ import annotations

import hashlib
from collections.abc import Callable
from dataclasses import dataclass

import coacd
import numpy as np
import trimesh
from manifold3d import CrossSection, JoinType, Manifold, Mesh

SEGMENTS = 40  # circular resolution: smooth enough to look round, small enough to stay a few thousand faces
MAX_HULLS = 8  # per object, so that contacts stay cheap
COACD_SEED = 0


@dataclass(frozen=True)
class Solid:
    """A collision solid; non-convex ones are decomposed by coacd into at most ``max_hulls``."""

    shape: Manifold
    convex: bool = True
    max_hulls: int = 1


def revolve(profile: list[tuple[float, float]], segments: int = SEGMENTS) -> Manifold:
    """Solid of revolution about z of a closed (r, z) outline listed from the bottom axis point up."""
    return Manifold.revolve(CrossSection([np.asarray(profile, dtype=float)]), segments)


def cylinder(radius: float, height: float, z0: float = 0.0, radius_top: float = -1.0) -> Manifold:
    return Manifold.cylinder(height, radius, radius_top, SEGMENTS).translate((0.0, 0.0, z0))


def box(size: tuple[float, float, float], center: tuple[float, float, float]) -> Manifold:
    return Manifold.cube(size, center=True).translate(center)


def rounded_box(
    width_x: float, width_y: float, height: float, radius: float, top: tuple[float, float] | None = None
) -> Manifold:
    """Box with rounded vertical edges, bottom at z = 0; ``top`` (x, y widths) makes it taper."""
    core = CrossSection.square((width_x - 2 * radius, width_y - 2 * radius), center=True)
    outline = core.offset(radius, JoinType.Round, circular_segments=24)
    scale_top = (1.0, 1.0) if top is None else (top[0] / width_x, top[1] / width_y)
    return outline.extrude(height, scale_top=scale_top)


def prism_along_x(radius: float, length: float, sides: int, x0: float = 0.0) -> Manifold:
    """A regular ``sides``-gon prism along +x from ``x0``, turned so that a flat face lies at the bottom
    (a faceted handle or barrel lying on a table does not roll)."""
    outline = CrossSection.circle(radius, sides).rotate(180.0 / sides)
    return outline.extrude(length).rotate((0.0, 90.0, 0.0)).rotate((90.0, 0.0, 0.0)).translate((x0, 0.0, 0.0))


def profile_curve(radius: Callable[[np.ndarray], np.ndarray], z: np.ndarray) -> list[tuple[float, float]]:
    """Closed (r, z) outline from sampled radii along z (ends on the axis)."""
    r = radius(z)
    return [(0.0, float(z[0]))] + [(float(a), float(b)) for a, b in zip(r, z, strict=True)] + [(0.0, float(z[-1]))]


def flatten_bottom(shape: Manifold, depth: float) -> Manifold:
    """Cut the lowest ``depth`` off, giving a round shape a flat patch to rest on (real fruit is soft)."""
    bottom = shape.bounding_box()[2]
    return shape.trim_by_plane((0.0, 0.0, 1.0), bottom + depth)


def on_table(shape: Manifold) -> Manifold:
    """``shape`` moved up so that its lowest point is at z = 0."""
    return shape.translate((0.0, 0.0, -shape.bounding_box()[2]))


def to_trimesh(shape: Manifold) -> trimesh.Trimesh:
    mesh = shape.to_mesh()
    return trimesh.Trimesh(np.asarray(mesh.vert_properties)[:, :3], np.asarray(mesh.tri_verts), process=True)


_coacd_cache: dict[str, list[trimesh.Trimesh]] = {}


def convex_parts(solid: Solid) -> list[trimesh.Trimesh]:
    mesh = to_trimesh(solid.shape)
    if solid.convex:
        return [mesh.convex_hull]
    # Identical solids (same trigger head on every spray bottle) are decomposed once per run.
    key = hashlib.sha256(mesh.vertices.round(6).tobytes() + mesh.faces.tobytes()).hexdigest() + str(solid.max_hulls)
    if key not in _coacd_cache:
        _coacd_cache[key] = decompose(mesh, solid.max_hulls)
    return _coacd_cache[key]


def decompose(mesh: trimesh.Trimesh, max_hulls: int) -> list[trimesh.Trimesh]:
    """At most ``max_hulls`` convex hulls covering the watertight ``mesh`` (coacd, seeded: the same hulls every run)."""
    coacd.set_log_level("error")
    parts = coacd.run_coacd(
        coacd.Mesh(mesh.vertices, mesh.faces),
        threshold=0.03,
        max_convex_hull=max_hulls,
        mcts_iterations=100,
        seed=COACD_SEED,
    )
    return [trimesh.Trimesh(v, f).convex_hull for v, f in parts]


def to_manifold(mesh: trimesh.Trimesh) -> Manifold:
    return Manifold(Mesh(np.asarray(mesh.vertices, np.float32), np.asarray(mesh.faces, np.uint32)))
