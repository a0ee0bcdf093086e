"""Build the object catalog: ``python -m assets.generate_objects``.

Every object is modelled procedurally (``assets.generator``: manifold3d solids built in
centimetres) from a few visual parts and a list of collision solids.  A visual part is either a
plain colour or a texture painted by the generator (a printed label, a fruit's skin) with UV
coordinates written into its OBJ; its material sets how glossy it is.  A collision solid that is
convex becomes its own hull; a non-convex one (banana, trigger head, tape roll) is split by coacd,
run here once so that users never wait for it.  The outputs (``objects/<variant>/visual_<k>.obj``,
``texture_<k>.png``, ``collision_<k>.obj`` and ``objects/catalog.json``) are committed; running
this again rewrites them byte for byte.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import time
from pathlib import Path

import coacd
import cv2
import numpy as np

from assets.generator.solids import MAX_HULLS, convex_parts, to_trimesh
from assets.generator.uv import texcoords, write_obj
from assets.generator.variants import VARIANTS, Variant
from assets.object_asset import CATEGORIES, SPLITS

OBJECTS_DIR = Path(__file__).resolve().parent / "objects"


def _part_rng(variant: str, part: int) -> np.random.Generator:
    """A generator seeded by the variant id and part index: textures do not depend on build order."""
    digest = hashlib.sha256(f"{variant}/{part}".encode()).digest()
    return np.random.default_rng(int.from_bytes(digest[:8], "little"))


def build_variant(variant: Variant, out_dir: Path) -> dict:
    if variant.category not in CATEGORIES:
        raise ValueError(f"category of {variant.variant}: {variant.category!r} is not one of {CATEGORIES}")
    if variant.split not in SPLITS:
        raise ValueError(f"split of {variant.variant}: {variant.split!r} is not one of {SPLITS}")
    model = variant.build()
    visuals = [to_trimesh(part.shape) for part in model.visual]
    hulls = [hull for solid in model.collision for hull in convex_parts(solid)]
    if len(hulls) > MAX_HULLS:
        raise ValueError(f"{variant.variant} has {len(hulls)} collision hulls, at most {MAX_HULLS} allowed")
    # Mesh frame convention: resting face at z = 0, centred in x/y (see ObjectAsset).
    lower, upper = np.min([m.bounds[0] for m in visuals], 0), np.max([m.bounds[1] for m in visuals], 0)
    offset = -np.array([(lower[0] + upper[0]) / 2, (lower[1] + upper[1]) / 2, lower[2]])
    folder = out_dir / variant.variant
    folder.mkdir(parents=True)
    parts = []
    for k, (part, mesh) in enumerate(zip(model.visual, visuals, strict=True)):
        texture = None
        uv = None
        if part.painter is not None:
            uv = texcoords(mesh, part.projection)
            texture = f"{variant.variant}/texture_{k}.png"
            image = part.painter.paint(_part_rng(variant.variant, k))
            cv2.imwrite(
                str(out_dir / texture), cv2.cvtColor(image, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_PNG_COMPRESSION, 9]
            )
        write_obj(folder / f"visual_{k}.obj", mesh.copy().apply_translation(offset), uv)
        parts.append(
            {
                "mesh": f"{variant.variant}/visual_{k}.obj",
                "rgba": [round(c, 3) for c in part.color],
                "texture": texture,
                "specular": part.finish.specular,
                "shininess": part.finish.shininess,
            }
        )
    for k, hull in enumerate(hulls):
        write_obj(folder / f"collision_{k}.obj", hull.copy().apply_translation(offset))
    return {
        "variant": variant.variant,
        "name": variant.name,
        "category": variant.category,
        "color": variant.color,
        "shape": variant.shape,
        "size_cm": [round(float(v), 2) for v in upper - lower],
        "mass_kg": variant.mass_kg,
        "friction": variant.friction,
        "nouns": list(variant.nouns),
        "category_nouns": list(variant.category_nouns),
        "visual_parts": parts,
        "collision_meshes": [f"{variant.variant}/collision_{k}.obj" for k in range(len(hulls))],
        "upright": variant.upright,
        "split": variant.split,
    }


def generate(out_dir: Path = OBJECTS_DIR) -> list[dict]:
    """Rebuild every variant's meshes, textures and the catalog file in ``out_dir`` (replacing what was there)."""
    coacd.set_log_level("error")
    if out_dir.exists():
        shutil.rmtree(out_dir)
    out_dir.mkdir(parents=True)
    records = [build_variant(variant, out_dir) for variant in VARIANTS]
    (out_dir / "catalog.json").write_text(json.dumps(records, indent=1) + "\n")
    return records


def main() -> None:
    start = time.perf_counter()
    records = generate()
    for record in records:
        size = " x ".join(f"{v:.1f}" for v in record["size_cm"])
        print(f"{record['variant']:26s} {record['split']:15s} {size:>20s} cm  hulls={len(record['collision_meshes'])}")
    print(f"{len(records)} objects written to {OBJECTS_DIR} in {time.perf_counter() - start:.1f} s")


if __name__ == "__main__":
    main()
