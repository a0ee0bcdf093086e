"""The ``hifics-sim scene`` picture: the observe view, the target outlined, its query ladder below."""

from __future__ import annotations

import textwrap
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from assets.packs import scene_objects
from hifics_sim.figures import label, outline_mask, save_png, text_panel
from hifics_sim.world import TabletopWorld
from scenes import Scene, sample_scene


def object_masks(segmentation: np.ndarray, count: int) -> list[np.ndarray]:
    """Boolean mask of each of ``count`` scene objects in a segmentation image."""
    return [segmentation == index for index in range(count)]


def draw_scene(scene: Scene, rgb: np.ndarray, segmentation: np.ndarray) -> np.ndarray:
    target_mask = segmentation == scene.target
    image = outline_mask(rgb, target_mask, color=(0, 255, 0))
    target = scene.objects[scene.target]
    image = label(
        image, f"level {scene.level}  seed {scene.seed}  target: {target.asset.variant} ({target.asset.split})"
    )
    characters = image.shape[1] // 9  # what fits across the panel
    lines = []
    for q in scene.ladder or []:
        step = f"A={q.count}  SA if grounded here: {100 - 25 * (q.count - scene.ladder[0].count)}   {q.text}"
        lines += textwrap.wrap(step, width=characters, subsequent_indent="        ")
    attributes = textwrap.wrap(
        "target attributes: " + ", ".join(f"{k}={v}" for k, v in target.attributes.items()), width=characters
    )
    return np.concatenate([image, text_panel([*attributes, *lines], image.shape[1])], axis=0)


def scene_figure(
    level: int,
    seed: int,
    out: str,
    target_category: str | None = None,
    objects: str = "seen",
    object_packs: Sequence[str | Path] | None = None,
) -> np.ndarray:
    """The scene's top view with the target outlined and its ladder below, saved to ``out``.

    ``object_packs``: asset-pack folders whose objects join the catalog's (None: ``$HIFICS_OBJECT_PACKS``)."""
    world = TabletopWorld(object_assets=scene_objects(object_packs)[0])
    try:
        scene = sample_scene(level, seed, target_category=target_category, objects=objects, world=world)
        frame = world.render_wrist(depth=False)
        figure = draw_scene(scene, frame.rgb, frame.segmentation)
    finally:
        world.close()
    save_png(out, figure)
    return figure
