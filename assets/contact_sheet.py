"""Contact sheets of the object catalog: one labelled render per object, tiled into one image per split."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import cv2
import mujoco
import numpy as np

from assets import _gl  # noqa: F401  (the GL backend; the package's __init__ selected it before this module ran)
from assets.catalog import add_object_body
from assets.object_asset import SPLITS, ObjectAsset
from assets.packs import scene_objects

SPACING = 1.0  # metres between objects, so that no neighbour enters a tile
CHECKER_CM = 2.0  # floor squares, a scale reference in every tile
LABEL_LINE_HEIGHT = 18  # pixels per label line at the largest text size
FONT = cv2.FONT_HERSHEY_SIMPLEX
LABEL_FULL_WIDTH = 230  # tiles narrower than this shrink their label text
HEADER_HEIGHT = 30


def _scene(assets: list[ObjectAsset], columns: int) -> mujoco.MjSpec:
    spec = mujoco.MjSpec()
    spec.visual.headlight.ambient = (0.4, 0.4, 0.4)
    spec.visual.headlight.diffuse = (0.4, 0.4, 0.4)
    spec.add_texture(
        name="checker",
        type=mujoco.mjtTexture.mjTEXTURE_2D,
        builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER,
        rgb1=(0.86, 0.86, 0.84),
        rgb2=(0.74, 0.74, 0.72),
        width=64,
        height=64,
    )
    # With texuniform, a texrepeat of n gives n checker squares per metre (measured on a top view).
    floor = spec.add_material(name="floor", texrepeat=(100.0 / CHECKER_CM,) * 2, texuniform=True, specular=0.1)
    floor.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "checker"
    spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=(0.0, 0.0, 0.05), material="floor")
    spec.worldbody.add_light(type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL, dir=(0.3, 0.5, -1.0), diffuse=(0.45,) * 3)
    for index, asset in enumerate(assets):
        row, column = divmod(index, columns)
        add_object_body(spec.worldbody, asset, asset.variant, (column * SPACING, -row * SPACING, 0.0))
    return spec


def _label(tile: np.ndarray, asset: ObjectAsset) -> np.ndarray:
    size = " x ".join(f"{v:.1f}" for v in asset.size_cm)
    lines = (f"{asset.color} {asset.name}", f"{size} cm  {asset.mass_kg * 1000:.0f} g", asset.split)
    # Small tiles get smaller text (the same on every tile, so tiles stay the same height).
    scale = 0.45 * min(1.0, tile.shape[1] / LABEL_FULL_WIDTH)
    step = round(LABEL_LINE_HEIGHT * scale / 0.45)
    strip = np.full((step * len(lines) + 6, tile.shape[1], 3), 255, np.uint8)
    for k, text in enumerate(lines):
        cv2.putText(strip, text, (4, step * (k + 1)), FONT, scale, (0, 0, 0), 1, cv2.LINE_AA)
    return np.vstack([tile, strip])


def render_contact_sheet(
    out_path: str | Path,
    image_size: int = 256,
    columns: int = 6,
    split: str | None = None,
    variants: Sequence[str] | None = None,
    object_packs: Sequence[str | Path] | None = None,
) -> Path:
    """Render the catalog objects (and those of ``object_packs``, asset-pack folders; None: ``$HIFICS_OBJECT_PACKS``) of ``split``
    (None: all), or just ``variants``, each labelled with its colour, name, size, mass and split,
    into one PNG at ``out_path``; returns the path."""
    if image_size < 64:
        raise ValueError(f"image_size must be at least 64 pixels, got {image_size}")
    if columns < 1:
        raise ValueError(f"columns must be at least 1, got {columns}")
    if split is not None and split not in SPLITS:
        raise ValueError(f"split must be one of {SPLITS} or None, got {split!r}")
    assets = [asset for asset in scene_objects(object_packs)[0] if split is None or asset.split == split]
    if variants is not None:
        by_variant = {asset.variant: asset for asset in assets}
        unknown = [variant for variant in variants if variant not in by_variant]
        if unknown:
            raise ValueError(f"variants {unknown} are not in the catalog{'' if split is None else f' split {split!r}'}")
        assets = [by_variant[variant] for variant in variants]
    model = _scene(assets, columns).compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    camera = mujoco.MjvCamera()
    camera.type = mujoco.mjtCamera.mjCAMERA_FREE
    camera.azimuth, camera.elevation = 225.0, -35.0  # from the front-left, looking down
    tiles = []
    with mujoco.Renderer(model, image_size, image_size) as renderer:
        renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False
        renderer.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
        for asset in assets:
            centre = data.body(asset.variant).xpos.copy()
            extents = np.asarray(asset.size_cm) / 100.0
            centre[2] += extents[2] / 2
            camera.lookat[:] = centre
            camera.distance = 1.6 * float(np.linalg.norm(extents)) + 0.08
            renderer.update_scene(data, camera)
            tiles.append(_label(renderer.render(), asset))
    rows = math.ceil(len(tiles) / columns)
    blank = np.full_like(tiles[0], 255)
    tiles += [blank] * (rows * columns - len(tiles))
    grid = np.vstack([np.hstack(tiles[r * columns : (r + 1) * columns]) for r in range(rows)])
    header = np.full((HEADER_HEIGHT, grid.shape[1], 3), 255, np.uint8)
    which = "" if split is None else f" ({split})"
    title = f"hifics-sim object catalog{which}: {len(assets)} objects, floor squares {CHECKER_CM:.0f} cm"
    cv2.putText(header, title, (6, 21), FONT, 0.6, (0, 0, 0), 1, cv2.LINE_AA)
    out = Path(out_path)
    out.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(out), cv2.cvtColor(np.vstack([header, grid]), cv2.COLOR_RGB2BGR)):
        raise ValueError(f"out_path {out} could not be written as an image")
    return out


def render_split_sheets(
    out_path: str | Path, image_size: int = 256, columns: int = 6, object_packs: Sequence[str | Path] | None = None
) -> list[Path]:
    """One contact sheet per split: ``out_path`` ``sheet.png`` gives ``sheet_seen.png``,
    ``sheet_novel-instance.png`` and ``sheet_novel-class.png`` (a split no object has is skipped);
    returns their paths."""
    out = Path(out_path)
    splits = {asset.split for asset in scene_objects(object_packs)[0]}
    return [
        render_contact_sheet(
            out.with_name(f"{out.stem}_{split}{out.suffix}"), image_size, columns, split, object_packs=object_packs
        )
        for split in SPLITS
        if split in splits
    ]
