"""Asset packs: a researcher's own objects (meshes + ``pack.json``) in the benchmark's scenes.

A pack is a folder::

    DIR/pack.json
    DIR/<meshes and textures the pack names, by relative path>

Every path must stay inside ``DIR`` once resolved: no absolute paths, no ``..`` out of it, no
symlink (to a file or a folder) that leads out of it.

``pack.json``::

    {"name": "my-lab", "license": "CC-BY-4.0", "attribution": "scans by ...",
     "objects": [{"id": "mug", "mesh": "meshes/mug.obj", "texture": "textures/mug.png",
                  "name": "mug", "category": "food container", "color": "white", "shape": "cylindrical",
                  "nouns": ["mug", "cup"], "split": "novel-class",
                  "mass_kg": 0.25, "friction": 0.8, "size_cm": 9.5}]}

Per object: ``mesh`` (OBJ, STL, PLY or GLB of at most ``MAX_MESH_FACES`` faces; +z up, metres; an
OBJ's or GLB's texture coordinates are kept), optional ``texture`` (a PNG or JPEG image for those
coordinates; a JPEG is stored as a PNG, as MuJoCo reads), ``name``, ``category`` (one of
``CATEGORIES``), ``color``, ``shape``, ``nouns`` (``nouns[0] == name``), ``split``
(``SPLITS``), ``mass_kg`` or ``density_kg_m3``, optional ``friction`` (default 0.8), and
optional ``scale`` (a factor) or ``size_cm`` (the largest extent after scaling), optional
``rgba`` (the colour of an untextured mesh).

Preparation runs once per object and is cached under ``$XDG_CACHE_HOME/hifics_sim/packs/<hash>``
(the hash of the mesh, the texture and the fields preparation reads): the mesh is moved to the
catalog's frame (resting face at z = 0, centred), split into convex hulls by coacd, weighed (mass
from the mesh volume when a density is given), and dropped on a plane in MuJoCo to check that it
rests where it is put. Several processes preparing the same pack take turns (``cache_lock``).
``prepared.json`` records the sha256 of each file prepared; an entry whose files do not match it
(a disk error, an interrupted copy, a hand edit) is prepared again.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import re
import shutil
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import trimesh
from PIL import Image

from assets.cache import cache_lock, cache_root, sha256_of
from assets.object_asset import CATEGORIES, SPLITS, ObjectAsset, VisualPart
from assets.panda import PANDA_MAX_OPENING_M

PACK_FILE = "pack.json"
MESH_SUFFIXES = (".obj", ".stl", ".ply", ".glb")
PREPARATION_VERSION = 2  # bump when preparation changes what it writes (2: file hashes in prepared.json)
# Scans and CAD exports can reach millions of faces, which every env build then loads and renders
# (2 M faces: 20 s and 2.2 GB per build); the catalog's meshes have at most ~3,000.
MAX_MESH_FACES = 200_000
TEXTURE_FORMATS = ("PNG", "JPEG")
# The narrowest horizontal extent must fit the Panda's opening with 4 mm to spare (7.6 cm).
MAX_GRASP_WIDTH_CM = PANDA_MAX_OPENING_M * 100.0 - 0.4
MAX_EXTENT_CM = 30.0
MIN_EXTENT_CM = 1.0
MAX_REST_TILT_DEG = 20.0  # an object tipped further after settling is rejected (here and in scene settling)
DEFAULT_FRICTION = 0.8
_NAME = re.compile(r"^[A-Za-z0-9_-]+$")
_REQUIRED = ("id", "mesh", "name", "category", "color", "shape", "nouns", "split")
_OPTIONAL = ("texture", "mass_kg", "density_kg_m3", "friction", "scale", "size_cm", "rgba")


class PackError(ValueError):
    """A pack that cannot be used, with the object and field at fault."""


@dataclass(frozen=True)
class AssetPack:
    """A loaded pack: its objects (ready for scenes) and what a results report must say about it."""

    path: Path
    name: str
    license: str
    attribution: str
    content_hash: str  # of pack.json and every file it names: run configs pin it
    objects: tuple[ObjectAsset, ...]

    def describe(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "path": str(self.path),
            "license": self.license,
            "attribution": self.attribution,
            "hash": self.content_hash,
            "objects": [asset.variant for asset in self.objects],
        }


def load_pack(path: str | Path) -> AssetPack:
    """Validate the pack in folder ``path`` and prepare its objects (once; then from the cache).

    Args:
        path: a folder holding ``pack.json`` and the files it names.

    Returns:
        The pack: its objects ready for scenes, its licence, attribution and content hash.

    Raises:
        PackError: a field, a path or a mesh is not usable; the message names the object and the field.
    """
    folder = Path(path).expanduser().resolve()
    index = folder / PACK_FILE
    if not index.is_file():
        raise PackError(f"{folder} is not an asset pack: it has no {PACK_FILE}")
    try:
        data = json.loads(index.read_text())
    except json.JSONDecodeError as error:
        raise PackError(f"{index} is not valid JSON: {error}") from error
    if not isinstance(data, dict):
        raise PackError(f"{index} must hold a JSON object with 'name', 'license', 'attribution' and 'objects'")
    for key in ("name", "license", "attribution"):
        if not isinstance(data.get(key), str) or not data[key].strip():
            raise PackError(f"{index}: field {key!r} must be a non-empty string")
    if not _NAME.match(data["name"]):
        raise PackError(f"{index}: field 'name' must be letters, digits, '-' or '_', got {data['name']!r}")
    objects = data.get("objects")
    if not isinstance(objects, list) or not objects:
        raise PackError(f"{index}: field 'objects' must be a non-empty list")
    records = [_check_record(folder, data["name"], record, number) for number, record in enumerate(objects)]
    ids = [record["id"] for record in records]
    repeated = sorted({i for i in ids if ids.count(i) > 1})
    if repeated:
        raise PackError(f"{index}: object ids must be unique, repeated: {repeated}")
    digest = hashlib.sha256(index.read_bytes())
    for record in records:
        for key in ("mesh", "texture"):
            if record.get(key):
                digest.update((folder / record[key]).read_bytes())
    assets = tuple(_prepare(folder, data["name"], record) for record in records)
    return AssetPack(
        path=folder,
        name=data["name"],
        license=data["license"],
        attribution=data["attribution"],
        content_hash=digest.hexdigest()[:12],
        objects=assets,
    )


def load_packs(paths: Sequence[str | Path]) -> list[AssetPack]:
    packs = [load_pack(path) for path in paths]
    names = [pack.name for pack in packs]
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        raise PackError(f"asset packs must have distinct names, repeated: {repeated}")
    return packs


# ---------------------------------------------------------------- validation


def _check_record(folder: Path, pack: str, record: object, number: int) -> dict[str, Any]:
    where = f"{folder / PACK_FILE}: object #{number}"
    if not isinstance(record, dict):
        raise PackError(f"{where} must be a JSON object")
    if isinstance(record.get("id"), str):
        where = f"{folder / PACK_FILE}: object {record['id']!r}"
    missing = [key for key in _REQUIRED if key not in record]
    unknown = sorted(set(record) - set(_REQUIRED) - set(_OPTIONAL))
    if missing or unknown:
        raise PackError(f"{where}: missing fields {missing}, unknown fields {unknown} (known: {_REQUIRED + _OPTIONAL})")

    def fail(field: str, message: str) -> PackError:
        return PackError(f"{where}: field {field!r}: {message}")

    def inside_pack(field: str) -> Path:
        given = record[field]
        if not isinstance(given, str) or not given.strip():
            raise fail(field, f"must be a path relative to the pack folder, got {given!r}")
        if Path(given).is_absolute():
            raise fail(field, f"{given!r} is an absolute path; paths must be relative and stay inside the pack folder")
        try:
            # resolve() follows symlinks, so a linked file or folder that leads out is caught as '..' is
            resolved = (folder / given).resolve()
        except (OSError, RuntimeError) as error:  # a symlink loop
            raise fail(field, f"{given!r} cannot be resolved: {error}") from error
        if not resolved.is_relative_to(folder):
            raise fail(
                field,
                f"{given!r} leads to {resolved}, outside the pack folder {folder}; paths must stay inside the "
                "pack folder (copy the file in rather than linking to it)",
            )
        return resolved

    for key in ("id", "name", "color", "shape"):
        if not isinstance(record[key], str) or not record[key].strip():
            raise fail(key, f"must be a non-empty string, got {record[key]!r}")
    if not _NAME.match(record["id"]):
        raise fail("id", f"must be letters, digits, '-' or '_', got {record['id']!r}")
    if record["category"] not in CATEGORIES:
        raise fail("category", f"{record['category']!r} is not one of {CATEGORIES}")
    if record["split"] not in SPLITS:
        raise fail("split", f"{record['split']!r} is not one of {SPLITS}")
    nouns = record["nouns"]
    if not isinstance(nouns, list) or not nouns or not all(isinstance(n, str) and n.strip() for n in nouns):
        raise fail("nouns", f"must be a non-empty list of strings, got {nouns!r}")
    if nouns[0] != record["name"]:
        raise fail("nouns", f"must start with the name {record['name']!r}, got {nouns[0]!r}")
    mesh = inside_pack("mesh")
    if Path(record["mesh"]).suffix.lower() not in MESH_SUFFIXES:
        raise fail("mesh", f"{record['mesh']!r} must be one of {MESH_SUFFIXES}")
    if not mesh.is_file():
        raise fail("mesh", f"{mesh} does not exist")
    if record.get("texture") is not None:
        texture = inside_pack("texture")
        if not texture.is_file():
            raise fail("texture", f"{texture} does not exist")
        problem = _texture_problem(texture)
        if problem:
            raise fail("texture", f"{record['texture']!r} {problem}; give a PNG or JPEG image")
    if ("mass_kg" in record) == ("density_kg_m3" in record):
        raise fail("mass_kg", "give exactly one of 'mass_kg' and 'density_kg_m3'")
    for key, low, high in (("mass_kg", 0.005, 3.0), ("density_kg_m3", 10.0, 5000.0), ("friction", 0.1, 2.0)):
        if key in record and not (_is_number(record[key]) and low <= record[key] <= high):
            raise fail(key, f"must be a number in [{low}, {high}], got {record[key]!r}")
    if "scale" in record and "size_cm" in record:
        raise fail("scale", "give at most one of 'scale' and 'size_cm'")
    for key in ("scale", "size_cm"):
        if key in record and not (_is_number(record[key]) and record[key] > 0):
            raise fail(key, f"must be a positive number, got {record[key]!r}")
    if "rgba" in record:
        rgba = record["rgba"]
        if not (isinstance(rgba, list) and len(rgba) == 4 and all(_is_number(c) and 0 <= c <= 1 for c in rgba)):
            raise fail("rgba", f"must be 4 numbers in [0, 1], got {rgba!r}")
    return record


def _is_number(value: object) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _texture_problem(texture: Path) -> str | None:
    """What keeps ``texture`` from being a PNG or JPEG image, or None.

    Checked here because MuJoCo's own error names the staging folder the drop test compiles from,
    which is gone by the time the error is read.
    """
    try:
        with Image.open(texture) as image:
            if image.format not in TEXTURE_FORMATS:
                return f"is a {image.format} image"
            image.verify()  # chunk checksums: catches a truncated or damaged PNG without decoding it
    except (OSError, SyntaxError) as error:  # Pillow's UnidentifiedImageError is an OSError
        return f"could not be read as an image ({error})"
    return None


# ---------------------------------------------------------------- preparation


def _prepare(folder: Path, pack: str, record: dict[str, Any]) -> ObjectAsset:
    mesh_path = folder / record["mesh"]
    texture = folder / record["texture"] if record.get("texture") else None
    textured = texture is not None
    recipe = {key: record.get(key) for key in ("scale", "size_cm", "mass_kg", "density_kg_m3", "friction")}
    digest = hashlib.sha256(json.dumps([PREPARATION_VERSION, recipe], sort_keys=True).encode())
    digest.update(mesh_path.read_bytes())
    if texture is not None:
        digest.update(texture.read_bytes())
    prepared = cache_root() / "packs" / f"{pack}-{record['id']}-{digest.hexdigest()[:16]}"
    summary = _intact_summary(prepared, textured)
    if summary is None:
        with cache_lock(prepared):
            summary = _intact_summary(prepared, textured)  # another process may have prepared it meanwhile
            if summary is None:
                summary = _prepare_into(prepared, folder, record, mesh_path, texture)
    return _object_asset(prepared, f"{pack}_{record['id']}", record, summary, textured=textured)


def _intact_summary(prepared: Path, textured: bool) -> dict | None:
    """The ``prepared.json`` of the cache entry ``prepared`` if every file it lists has the sha256 it
    records; None for an entry that is missing, incomplete or damaged, so that it is prepared again."""
    try:
        summary = json.loads((prepared / "prepared.json").read_text())
        names = ["visual_0.obj", *(["texture.png"] if textured else [])]
        names += [f"collision_{k}.obj" for k in range(summary["hulls"])]
        intact = summary["files"] == {name: sha256_of(prepared / name) for name in names}
        return summary if intact and len(summary["size_cm"]) == 3 and _is_number(summary["mass_kg"]) else None
    except (OSError, ValueError, KeyError, TypeError):  # missing files, bad JSON, fields missing or mistyped
        return None


def _object_asset(folder: Path, variant: str, record: dict[str, Any], summary: dict, textured: bool) -> ObjectAsset:
    """The ``ObjectAsset`` of a prepared object whose files are in ``folder``."""
    rgba = tuple(record.get("rgba", (1.0, 1.0, 1.0, 1.0) if textured else (0.7, 0.7, 0.7, 1.0)))
    part = VisualPart(
        mesh=folder / "visual_0.obj",
        rgba=rgba,
        texture=folder / "texture.png" if textured else None,
        specular=0.3,
        shininess=0.3,
    )
    return ObjectAsset(
        variant=variant,
        name=record["name"],
        category=record["category"],
        color=record["color"],
        shape=record["shape"],
        size_cm=tuple(summary["size_cm"]),
        mass_kg=summary["mass_kg"],
        friction=float(record.get("friction", DEFAULT_FRICTION)),
        nouns=tuple(record["nouns"]),
        category_nouns=_category_nouns(record["category"]),
        visual_parts=(part,),
        collision_meshes=tuple(folder / f"collision_{k}.obj" for k in range(summary["hulls"])),
        upright=True,
        split=record["split"],
    )


def _category_nouns(category: str) -> tuple[str, ...]:
    """The catalog's words for ``category``, so a pack object is asked about as catalog objects are."""
    from assets.catalog import catalog

    return next(asset.category_nouns for asset in catalog() if asset.category == category)


def _prepare_into(
    prepared: Path, folder: Path, record: dict[str, Any], mesh_path: Path, texture: Path | None
) -> dict[str, Any]:
    """Prepare the object into the cache entry ``prepared``, replacing what is there; its summary."""
    from assets.generator.solids import MAX_HULLS, decompose
    from assets.generator.uv import CM, write_obj

    where = f"{folder / PACK_FILE}: object {record['id']!r}: field 'mesh'"
    visual = _read_mesh(mesh_path, where)
    # Geometry alone: vertices split only along texture seams are one, so a closed surface reads as one.
    solid = trimesh.Trimesh(visual.vertices, visual.faces, process=True)
    if not solid.is_watertight or not solid.is_volume:
        raise PackError(f"{where}: {mesh_path.name} is not a closed, consistently oriented surface (watertight)")
    extents_m = solid.extents
    scale = float(record.get("scale", 1.0))
    if "size_cm" in record:
        scale = record["size_cm"] / (100.0 * float(extents_m.max()))
    # Into the catalog's frame (see ObjectAsset), in centimetres as the generator's writer takes them.
    lower, upper = solid.bounds * scale
    offset = -np.array([(lower[0] + upper[0]) / 2, (lower[1] + upper[1]) / 2, lower[2]])
    to_cm = np.eye(4)
    to_cm[:3, :3] *= scale / CM
    to_cm[:3, 3] = offset / CM
    size_cm = (upper - lower) * 100.0
    if size_cm.max() > MAX_EXTENT_CM or size_cm.min() < MIN_EXTENT_CM:
        raise PackError(
            f"{where}: extents {np.round(size_cm, 1).tolist()} cm after scaling; each must be in "
            f"[{MIN_EXTENT_CM}, {MAX_EXTENT_CM}] cm (give 'scale' or 'size_cm' for a mesh not in metres)"
        )
    if min(size_cm[0], size_cm[1]) > MAX_GRASP_WIDTH_CM:
        raise PackError(
            f"{where}: {min(size_cm[0], size_cm[1]):.1f} cm across at its narrowest, wider than the "
            f"{MAX_GRASP_WIDTH_CM} cm the Panda's {PANDA_MAX_OPENING_M * 100:g} cm opening can close on (oversized)"
        )
    volume_m3 = float(solid.volume) * scale**3
    mass = float(record["mass_kg"]) if "mass_kg" in record else float(record["density_kg_m3"]) * volume_m3
    staging = Path(tempfile.mkdtemp(prefix=".staging-", dir=_parent(prepared)))
    try:
        uv = getattr(visual.visual, "uv", None)
        corners = None if uv is None or texture is None else np.asarray(uv)[np.asarray(visual.faces)]
        write_obj(staging / "visual_0.obj", visual.copy().apply_transform(to_cm), corners)
        if texture is not None:
            _write_png(texture, staging / "texture.png", f"{folder / PACK_FILE}: object {record['id']!r}")
        hulls = decompose(solid.copy().apply_transform(to_cm), MAX_HULLS)
        for k, hull in enumerate(hulls):
            write_obj(staging / f"collision_{k}.obj", hull)
        summary = {
            "size_cm": [round(float(v), 2) for v in size_cm],
            "mass_kg": round(mass, 4),
            "hulls": len(hulls),
            "files": {path.name: sha256_of(path) for path in sorted(staging.iterdir())},
        }
        (staging / "prepared.json").write_text(json.dumps(summary))
        tilt = _drop_tilt_deg(_object_asset(staging, "drop", record, summary, textured=texture is not None))
        if tilt > MAX_REST_TILT_DEG:
            raise PackError(
                f"{where}: after a drop on a plane it tipped {tilt:.0f} degrees; rotate the mesh so that the face "
                "it should rest on points down (-z)"
            )
        if prepared.exists():
            shutil.rmtree(prepared)  # an incomplete or damaged earlier entry (see _intact_summary)
        staging.rename(prepared)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return summary


def _read_mesh(mesh_path: Path, where: str) -> trimesh.Trimesh:
    """The mesh in ``mesh_path``; a PackError, before any costly step, for one unreadable or too large."""
    unreadable = f"{where}: {mesh_path.name} could not be read as a {mesh_path.suffix.lower()} mesh"
    try:
        mesh = trimesh.load(mesh_path, force="mesh", process=False)
    except Exception as error:  # each of trimesh's parsers fails in its own way (ValueError, IndexError, ...)
        raise PackError(f"{unreadable}: {type(error).__name__}: {error}") from error
    # An empty or garbage STL or OBJ parses as a mesh with no faces rather than failing.
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise PackError(f"{unreadable}: it holds no faces (is the file empty, truncated or of another format?)")
    if len(mesh.faces) > MAX_MESH_FACES:
        raise PackError(
            f"{where}: {mesh_path.name} has {len(mesh.faces)} faces, more than the limit of {MAX_MESH_FACES} "
            "(every env build loads and renders them); decimate it, e.g. with Blender's Decimate modifier or "
            "trimesh's simplify_quadric_decimation"
        )
    return mesh


def _write_png(texture: Path, target: Path, where: str) -> None:
    """``texture`` (checked a PNG or JPEG) as the PNG ``target``: MuJoCo decodes a ``.png`` file as a PNG."""
    with Image.open(texture) as image:
        if image.format == "PNG":
            shutil.copyfile(texture, target)
            return
        try:
            image.convert("RGB").save(target, format="PNG")
        except OSError as error:  # a truncated JPEG, which verify() does not check
            raise PackError(f"{where}: field 'texture': {texture.name} could not be decoded ({error})") from error


def _parent(prepared: Path) -> Path:
    prepared.parent.mkdir(parents=True, exist_ok=True)
    return prepared.parent


def _drop_tilt_deg(asset: ObjectAsset) -> float:
    """Tilt in degrees after ``asset`` is released 2 mm above a plane and left for 1.5 s."""
    import mujoco

    from assets.catalog import add_object_body

    spec = mujoco.MjSpec()
    spec.option.timestep = 0.002
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=(1.0, 1.0, 0.1), friction=(0.8, 0.005, 0.0001))
    add_object_body(spec.worldbody, asset, "object", (0.0, 0.0, 0.002))
    model = spec.compile()
    data = mujoco.MjData(model)
    for _ in range(750):
        mujoco.mj_step(model, data)
    w, x, y, _ = data.qpos[3:7]
    up = 1.0 - 2.0 * (x * x + y * y)
    return float(np.degrees(np.arccos(np.clip(up, -1.0, 1.0))))


# ---------------------------------------------------------------- the world's objects

PACKS_ENV_VAR = "HIFICS_OBJECT_PACKS"  # pack folders, separated by os.pathsep (':' on Linux)


def pack_paths(paths: Sequence[str | Path] | None = None) -> list[Path]:
    """``paths`` if given, else the folders named by ``$HIFICS_OBJECT_PACKS`` (none when unset)."""
    if paths is None:
        paths = [p for p in os.environ.get(PACKS_ENV_VAR, "").split(os.pathsep) if p.strip()]
    return [Path(p).expanduser().resolve() for p in paths]


def scene_objects(paths: Sequence[str | Path] | None = None) -> tuple[list[ObjectAsset], list[AssetPack]]:
    """The catalog plus every pack's objects (``pack_paths(paths)``), checked together against the
    split rules (a pack's novel-class name must not be a seen name, ...); and the packs themselves."""
    from assets.catalog import catalog, check_splits

    packs = load_packs(pack_paths(paths))
    assets = catalog() + [asset for pack in packs for asset in pack.objects]
    variants = [asset.variant for asset in assets]
    repeated = sorted({v for v in variants if variants.count(v) > 1})
    if repeated:
        raise PackError(f"object variants must be unique across the catalog and the packs, repeated: {repeated}")
    try:
        check_splits(assets)
    except ValueError as error:
        raise PackError(f"with the packs {[pack.name for pack in packs]}: {error}") from error
    return assets, packs
