"""The object catalog (committed meshes in ``assets/objects``) and how to add an object to an MjSpec."""

from __future__ import annotations

import functools
import hashlib
import json
import math
from collections.abc import Sequence
from pathlib import Path

import mujoco
import numpy as np
import trimesh

from assets.object_asset import CATEGORIES, SPLITS, ObjectAsset, VisualPart

OBJECTS_DIR = Path(__file__).resolve().parent / "objects"
CATALOG_FILE = OBJECTS_DIR / "catalog.json"

VISUAL_GROUP = 2  # renderers show geom groups 0-2
COLLISION_GROUP = 3  # hidden by default: hulls take part in contacts only
CONDIM = 4  # sliding + torsional friction: a pinched object resists spinning about the finger axis
TORSIONAL_FRICTION = 0.005  # metres (MuJoCo's default)
ROLLING_FRICTION = 0.0001


def _record_to_asset(record: dict) -> ObjectAsset:
    if record["category"] not in CATEGORIES:
        raise ValueError(
            f"{CATALOG_FILE}: category {record['category']!r} of {record['variant']!r} not in {CATEGORIES}"
        )
    if record["split"] not in SPLITS:
        raise ValueError(f"{CATALOG_FILE}: split {record['split']!r} of {record['variant']!r} not in {SPLITS}")
    return ObjectAsset(
        variant=record["variant"],
        name=record["name"],
        category=record["category"],
        color=record["color"],
        shape=record["shape"],
        size_cm=tuple(record["size_cm"]),
        mass_kg=float(record["mass_kg"]),
        friction=float(record["friction"]),
        nouns=tuple(record["nouns"]),
        category_nouns=tuple(record["category_nouns"]),
        visual_parts=tuple(VisualPart(OBJECTS_DIR / p["mesh"], tuple(p["rgba"])) for p in record["visual_parts"]),
        collision_meshes=tuple(OBJECTS_DIR / path for path in record["collision_meshes"]),
        upright=bool(record["upright"]),
        split=record["split"],
    )


@functools.cache
def _load() -> tuple[ObjectAsset, ...]:
    records = json.loads(CATALOG_FILE.read_text())
    return tuple(_record_to_asset(record) for record in records)


def catalog() -> list[ObjectAsset]:
    """All object variants, in catalog order (a fresh list; the records themselves are immutable)."""
    return list(_load())


@functools.cache
def catalog_version() -> str:
    """A short content hash of catalog.json: run configs pin it, as the same seed gives other scenes on another catalog."""
    return hashlib.sha256(CATALOG_FILE.read_bytes()).hexdigest()[:12]


def get_asset(variant: str) -> ObjectAsset:
    for asset in _load():
        if asset.variant == variant:
            return asset
    known = ", ".join(asset.variant for asset in _load())
    raise ValueError(f"variant {variant!r} is not in the catalog; known variants: {known}")


@functools.cache
def _collision_masses(asset: ObjectAsset) -> tuple[float, ...]:
    """Split the asset's mass over its hulls by volume, so the body is uniformly dense."""
    volumes = [trimesh.load(path, force="mesh").volume for path in asset.collision_meshes]
    total = sum(volumes)
    return tuple(asset.mass_kg * volume / total for volume in volumes)


def _vector(value: Sequence[float], size: int, field: str) -> np.ndarray:
    array = np.asarray(value, dtype=float)
    if array.shape != (size,) or not np.all(np.isfinite(array)):
        raise ValueError(f"{field} must be {size} finite numbers, got {value!r}")
    return array


def add_object_body(
    parent: mujoco.MjsBody,
    asset: ObjectAsset,
    name: str,
    pos: Sequence[float],
    quat: Sequence[float] = (1.0, 0.0, 0.0, 0.0),
) -> mujoco.MjsBody:
    """Add ``asset`` as a free-floating body named ``name`` under ``parent`` (normally the worldbody).

    ``pos`` is where the asset's frame goes: its resting face is at the frame's z = 0, so a body at
    the table-top height rests on the table.  Every element added (geoms, the free joint, meshes)
    is named with the prefix ``f"{name}/"``.  Visual geoms (``visual_<k>``) are in geom group 2 and
    collide with nothing; collision hulls (``collision_<k>``) are in group 3, which renderers hide,
    and carry the asset's friction and all of its mass (split by hull volume).
    """
    if not isinstance(name, str) or not name:
        raise ValueError(f"name must be a non-empty string, got {name!r}")
    position = _vector(pos, 3, "pos")
    orientation = _vector(quat, 4, "quat")
    norm = float(np.linalg.norm(orientation))
    if not math.isfinite(norm) or norm < 1e-9:
        raise ValueError(f"quat must be a non-zero quaternion (w, x, y, z), got {quat!r}")

    # The parent body does not expose its spec, so the object is built in a spec of its own and
    # attached; attaching copies its meshes into the parent's spec under the same prefix.
    child = mujoco.MjSpec()
    body = child.worldbody.add_body(name="body", pos=position, quat=orientation / norm)
    body.add_freejoint(name="free")
    for k, part in enumerate(asset.visual_parts):
        mesh = f"{asset.variant}_visual_{k}"
        child.add_mesh(name=mesh, file=str(part.mesh))
        body.add_geom(
            name=f"visual_{k}",
            type=mujoco.mjtGeom.mjGEOM_MESH,
            meshname=mesh,
            rgba=part.rgba,
            group=VISUAL_GROUP,
            contype=0,
            conaffinity=0,
            mass=0.0,
        )
    for k, (path, mass) in enumerate(zip(asset.collision_meshes, _collision_masses(asset), strict=True)):
        mesh = f"{asset.variant}_collision_{k}"
        child.add_mesh(name=mesh, file=str(path))
        body.add_geom(
            name=f"collision_{k}",
            type=mujoco.mjtGeom.mjGEOM_MESH,
            meshname=mesh,
            group=COLLISION_GROUP,
            friction=(asset.friction, TORSIONAL_FRICTION, ROLLING_FRICTION),
            condim=CONDIM,
            mass=mass,
        )
    attached = parent.add_frame().attach_body(body, f"{name}/", "")
    attached.name = name
    return attached
