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

from assets.object_asset import CATEGORIES, SPLITS, ObjectAsset, VisualPart

OBJECTS_DIR = Path(__file__).resolve().parent / "objects"
CATALOG_FILE = OBJECTS_DIR / "catalog.json"

VISUAL_GROUP = 2  # renderers show geom groups 0-2
COLLISION_GROUP = 3  # hidden by default: hulls take part in contacts only
CONDIM = 4  # sliding + torsional friction: a pinched object resists spinning about the finger axis
TORSIONAL_FRICTION = 0.005  # metres (MuJoCo's default)
ROLLING_FRICTION = 0.0001
# Split rules (``check_splits``).
MIN_SEEN_PER_CATEGORY = 3  # a level-3 scene of seen objects only
MIN_NOVEL_INSTANCES_PER_CATEGORY = 2
MIN_NOVEL_CLASS_NAMES_PER_CATEGORY = 2
MIN_NOVEL_FRACTION = 0.25


def _record_to_asset(record: dict) -> ObjectAsset:
    if record["category"] not in CATEGORIES:
        raise ValueError(
            f"{CATALOG_FILE}: category {record['category']!r} of {record['variant']!r} not in {CATEGORIES}"
        )
    if record["split"] not in SPLITS:
        raise ValueError(f"{CATALOG_FILE}: split {record['split']!r} of {record['variant']!r} not in {SPLITS}")
    parts = tuple(
        VisualPart(
            mesh=OBJECTS_DIR / p["mesh"],
            rgba=tuple(p["rgba"]),
            texture=None if p["texture"] is None else OBJECTS_DIR / p["texture"],
            specular=float(p["specular"]),
            shininess=float(p["shininess"]),
        )
        for p in record["visual_parts"]
    )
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
        visual_parts=parts,
        collision_meshes=tuple(OBJECTS_DIR / path for path in record["collision_meshes"]),
        upright=bool(record["upright"]),
        split=record["split"],
    )


def check_splits(assets: Sequence[ObjectAsset]) -> None:
    """Raise a ``ValueError`` listing every way ``assets`` breaks the open-vocabulary split rules.

    - a ``novel-instance`` carries the name of a seen object of its category and differs from every
      seen object of that name in colour, shape or size;
    - a ``novel-class`` name, and each of its nouns, is no seen object's name or noun and no category
      noun, so no query word that training used refers to it;
    - per category: at least ``MIN_SEEN_PER_CATEGORY`` seen variants (a level-3 scene of seen objects),
      ``MIN_NOVEL_INSTANCES_PER_CATEGORY`` novel instances and ``MIN_NOVEL_CLASS_NAMES_PER_CATEGORY``
      novel-class names (a novel target in every category);
    - at least ``MIN_NOVEL_FRACTION`` of all objects are novel.
    """
    problems = []
    seen = [a for a in assets if a.split == "seen"]
    seen_words = {a.name for a in seen} | {noun for a in seen for noun in a.nouns}
    category_words = {noun for a in assets for noun in a.category_nouns}
    for asset in assets:
        if asset.split == "novel-instance":
            same_name = [a for a in seen if a.name == asset.name and a.category == asset.category]
            if not same_name:
                problems.append(f"novel instance {asset.variant!r}: no seen {asset.category} is named {asset.name!r}")
            for twin in same_name:
                if (twin.color, twin.shape, twin.size_cm) == (asset.color, asset.shape, asset.size_cm):
                    problems.append(
                        f"novel instance {asset.variant!r} has the colour, shape and size of seen {twin.variant!r}"
                    )
        elif asset.split == "novel-class":
            clashes = sorted(({asset.name} | set(asset.nouns)) & (seen_words | category_words))
            if clashes:
                problems.append(f"novel class {asset.variant!r}: {clashes} already name seen objects or a category")
    for category in CATEGORIES:
        members = [a for a in assets if a.category == category]
        seen_count = sum(a.split == "seen" for a in members)
        instances = sum(a.split == "novel-instance" for a in members)
        class_names = {a.name for a in members if a.split == "novel-class"}
        if seen_count < MIN_SEEN_PER_CATEGORY:
            problems.append(f"{category}: {seen_count} seen variants, a level-3 scene needs {MIN_SEEN_PER_CATEGORY}")
        if instances < MIN_NOVEL_INSTANCES_PER_CATEGORY:
            problems.append(
                f"{category}: {instances} novel instances, at least {MIN_NOVEL_INSTANCES_PER_CATEGORY} needed"
            )
        if len(class_names) < MIN_NOVEL_CLASS_NAMES_PER_CATEGORY:
            problems.append(
                f"{category}: novel-class names {sorted(class_names)}, at least {MIN_NOVEL_CLASS_NAMES_PER_CATEGORY} needed"
            )
    novel = sum(a.split != "seen" for a in assets)
    if assets and novel < MIN_NOVEL_FRACTION * len(assets):
        problems.append(f"{novel} of {len(assets)} objects are novel, at least {MIN_NOVEL_FRACTION:.0%} needed")
    if problems:
        raise ValueError("object splits break the rules:\n  " + "\n  ".join(problems))


@functools.cache
def _load() -> tuple[ObjectAsset, ...]:
    assets = tuple(_record_to_asset(record) for record in json.loads(CATALOG_FILE.read_text()))
    check_splits(assets)
    return assets


def catalog(split: str | None = None) -> list[ObjectAsset]:
    """The object variants of ``split`` (one of ``SPLITS``; None: all), in catalog order (a fresh
    list; the records themselves are immutable)."""
    if split is not None and split not in SPLITS:
        raise ValueError(f"split must be one of {SPLITS} or None, got {split!r}")
    return [asset for asset in _load() if split is None or asset.split == split]


@functools.cache
def catalog_version() -> str:
    """A short content hash of the catalog file, for run configs to pin the objects they used."""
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
    import trimesh  # here, not at the top: ``import assets`` (and every package above it) stays light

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
    is named with the prefix ``f"{name}/"``.  Visual geoms (``visual_<k>``) are in geom group 2,
    carry their material (and texture) and collide with nothing; collision hulls (``collision_<k>``) are in group 3, which renderers hide,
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
        # The geom keeps MuJoCo's default rgba, so the material's colour applies: a textured part's
        # material is white (the texture carries the colours), a plain part's is its colour.
        material = child.add_material(
            name=mesh,
            rgba=(1.0, 1.0, 1.0, 1.0) if part.texture is not None else part.rgba,
            specular=part.specular,
            shininess=part.shininess,
            reflectance=0.0,
        )
        if part.texture is not None:
            child.add_texture(name=mesh, type=mujoco.mjtTexture.mjTEXTURE_2D, file=str(part.texture))
            material.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = mesh
        body.add_geom(
            name=f"visual_{k}",
            type=mujoco.mjtGeom.mjGEOM_MESH,
            meshname=mesh,
            material=mesh,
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
