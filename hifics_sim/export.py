"""``hifics-sim export-dataset``: referring-segmentation data rendered from simulated scenes.

Layout of ``--out``::

    scenes/L{level}_S{seed}[_{objects}]/rgb.png, depth.npy, mask_{k}.png, scene.json   (one folder per scene)
    train.json, val.json, test.json, test_novel-instance.json, test_novel-class.json   (--layout native, the default)
    datasets/final_dataset/{split}/roborefit_{split}.json                  (--layout hifics)

Both layouts index the same scene folders with the same records; only the index files differ.
``native`` is :mod:`grounding.dataset`'s format (what ``train-grounder`` and ``eval-grounder``
read). ``hifics`` is what the HiFi-CS repository's ``VGDataLoader`` reads, so the paper's own
``training.py`` runs on the export unchanged: its config names
``./datasets/final_dataset/train/roborefit_train.json``, each record gains their ``num`` key (its
position in the split) and keeps every other key. Their loader opens ``rgb_path`` and
``mask_path`` relative to the current directory, not to the JSON file, and ``training.py`` must
run with its checkout's ``experiments/`` under that same directory anyway; so the index names the
scene files relative to the export root (the directory their script runs from) and no image is
copied. Masks are already what it reads: 8-bit greyscale, 255 on the object, 0 elsewhere.

Splits by seed range, so held-out scenes are never seen in training: train seeds start at
``SPLIT_SEED_BASE["train"]``, val and test at their own bases. Train and val scenes hold seen
objects only (``scenes.sample_scene(..., objects="seen")``): a novel object never appears in a
training image, not even as a distractor. The test split comes once per object split: ``test``
(seen scenes), ``test_novel-instance`` and ``test_novel-class`` (a target of that split among
distractors of every split, every object of the scene asked about). Every object of a scene is asked
about with every query of its ladder (templates and synonyms drawn per object). A scene folder
is complete once its ``scene.json`` exists; a rerun skips complete scenes (resumable), whatever
the layout, and rewrites the index of the layout asked for.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

SPLIT_SEED_BASE = {"train": 1_000_000, "val": 2_000_000, "test": 3_000_000}
# Data split -> object split of its scenes; the novel test splits reuse the test seeds (their scenes
# differ: sample_scene draws each object split from its own stream).
OBJECT_SPLITS = {
    "train": "seen",
    "val": "seen",
    "test": "seen",
    "test_novel-instance": "novel-instance",
    "test_novel-class": "novel-class",
}
SPLIT_FRACTIONS = {"train": 0.8, "val": 0.1, "test": 0.1}
LAYOUTS = ("native", "hifics")
HIFICS_INDEX = "datasets/final_dataset/{split}/roborefit_{split}.json"  # the path HiFi-CS's training config names


def split_sizes(scenes: int) -> dict[str, int]:
    """Scenes per split for ``scenes`` per level (at least one each in val and test)."""
    val = max(1, round(scenes * SPLIT_FRACTIONS["val"]))
    test = max(1, round(scenes * SPLIT_FRACTIONS["test"]))
    return {"train": max(1, scenes - val - test), "val": val, "test": test}


def _write_scene(world, scene, folder: Path) -> dict:
    """Render one settled scene into ``folder``; returns its scene.json content."""
    from grounding.dataset import save_depth, save_mask, save_rgb
    from scenes import AmbiguousTargetError, query_ladder

    frame = world.render_wrist()
    folder.mkdir(parents=True, exist_ok=True)
    save_rgb(folder / "rgb.png", frame.rgb)
    save_depth(folder / "depth.npy", frame.depth)
    objects = []
    for index, obj in enumerate(scene.objects):
        mask = frame.segmentation == index
        if not mask.any():
            continue
        save_mask(folder / f"mask_{index}.png", mask)
        rows, cols = np.nonzero(mask)
        try:
            # A distinct text seed per object: templates and synonyms vary across the data set.
            ladder = query_ladder(dataclasses.replace(scene, target=index), seed=scene.seed * 100 + index)
        except AmbiguousTargetError:
            ladder = []
        objects.append(
            {
                "index": index,
                "variant": obj.asset.variant,
                "split": obj.asset.split,
                "category": obj.asset.category,
                "name": obj.asset.name,
                "attributes": dict(obj.attributes),
                "bbox": [int(cols.min()), int(rows.min()), int(cols.max()) + 1, int(rows.max()) + 1],
                "queries": [{"text": q.text, "attributes": dict(q.attributes), "count": q.count} for q in ladder],
            }
        )
    record = {"level": scene.level, "seed": scene.seed, "target": scene.target, "objects": objects}
    temporary = folder / "scene.json.tmp"
    temporary.write_text(json.dumps(record, indent=1))
    os.replace(temporary, folder / "scene.json")
    return record


def _records(folder_name: str, scene: dict):
    from grounding.dataset import GroundingRecord

    for obj in scene["objects"]:
        for query in obj["queries"]:
            yield GroundingRecord(
                rgb_path=f"scenes/{folder_name}/rgb.png",
                mask_path=f"scenes/{folder_name}/mask_{obj['index']}.png",
                depth_path=f"scenes/{folder_name}/depth.npy",
                text=query["text"],
                attributes=query["attributes"],
                count=query["count"],
                level=scene["level"],
                category=obj["category"],
                name=obj["name"],
                seed=scene["seed"],
                split=obj["split"],
            )


def _write_index(records: list, out: Path, split: str, layout: str) -> Path:
    """Write one split's index of ``records`` in ``layout`` under ``out``; returns its path."""
    from grounding.dataset import write_split

    if layout == "native":
        return write_split(records, out, split)
    # Their loader only fails mid-training on a missing file; say which one now, as write_split does.
    for record in records:
        for name in (record.rgb_path, record.mask_path, record.depth_path):
            if not (out / name).is_file():
                raise OSError(f"{name} is missing under {out}: delete its scene folder and rerun to render it again")
    path = out / HIFICS_INDEX.format(split=split)
    path.parent.mkdir(parents=True, exist_ok=True)
    temporary = path.with_suffix(".json.tmp")
    temporary.write_text(json.dumps([{"num": num, **r.to_json()} for num, r in enumerate(records)], indent=1) + "\n")
    os.replace(temporary, path)
    return path


def export_dataset(
    out: Path,
    levels: list[int],
    scenes: int,
    image_size: tuple[int, int] = (640, 480),
    layout: str = "native",
    object_packs: Sequence[str | Path] | None = None,
) -> dict[str, int]:
    """Render ``scenes`` scenes per level and split, index them in ``layout``; returns the records per split.

    ``object_packs``: asset-pack folders whose objects join the catalog's (None: ``$HIFICS_OBJECT_PACKS``);
    their splits apply, so a pack's novel objects stay out of train and val."""
    from tqdm import tqdm

    from assets.packs import scene_objects
    from hifics_sim.robot import CameraConfig, SceneConfig
    from hifics_sim.world import TabletopWorld
    from scenes import sample_scene

    if layout not in LAYOUTS:
        raise ValueError(f"layout must be one of {LAYOUTS}, got {layout!r}")
    out.mkdir(parents=True, exist_ok=True)
    if not os.access(out, os.W_OK):
        raise OSError(f"output folder {out} is not writable")
    sizes = split_sizes(scenes)
    sizes.update({split: sizes["test"] for split in OBJECT_SPLITS if split not in sizes})
    seed_base = {split: SPLIT_SEED_BASE[split.partition("_")[0]] for split in OBJECT_SPLITS}
    jobs = [
        (split, level, seed_base[split] + index)
        for split, count in sizes.items()
        for level in levels
        for index in range(count)
    ]
    world = None
    by_split: dict[str, list] = {split: [] for split in sizes}
    try:
        for split, level, seed in tqdm(jobs, desc="export-dataset", unit="scene"):
            objects = OBJECT_SPLITS[split]
            folder_name = f"L{level}_S{seed}" if objects == "seen" else f"L{level}_S{seed}_{objects}"
            folder = out / "scenes" / folder_name
            done = folder / "scene.json"
            if done.is_file():
                record = json.loads(done.read_text())
            else:
                if world is None:
                    width, height = image_size
                    config = SceneConfig(camera=CameraConfig(width=width, height=height))
                    world = TabletopWorld(config, object_assets=scene_objects(object_packs)[0])
                scene = sample_scene(level, seed, objects=objects, world=world)
                record = _write_scene(world, scene, folder)
            by_split[split].extend(_records(folder_name, record))
    finally:
        if world is not None:
            world.close()
    for split, records in by_split.items():
        _write_index(records, out, split, layout)
    return {split: len(records) for split, records in by_split.items()}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from hifics_sim.cli import add_object_pack_option

    parser.add_argument("--out", required=True, type=Path, help="output folder (created; reruns resume)")
    parser.add_argument("--levels", type=int, nargs="+", default=[1, 2, 3], choices=(1, 2, 3), help="levels (default 1 2 3)")
    parser.add_argument(
        "--scenes",
        type=int,
        default=100,
        help="scenes per level, split 80/10/10 into train/val/test (seen objects), plus as many test scenes again"
        " per novel object split (default 100)",
    )
    parser.add_argument("--image-size", type=int, nargs=2, default=(640, 480), metavar=("W", "H"), help="image size (default 640 480)")
    parser.add_argument(
        "--layout",
        choices=LAYOUTS,
        default="native",
        help="index format: native (train.json ...) or hifics (datasets/final_dataset/<split>/roborefit_<split>.json, "
        "for the HiFi-CS repository's training.py run from --out; default native)",
    )
    add_object_pack_option(parser)


def run(args: argparse.Namespace) -> int:
    if args.scenes < 3:
        raise ValueError(f"--scenes must be >= 3 (one each for train, val and test), got {args.scenes}")
    counts = export_dataset(
        args.out, list(args.levels), args.scenes, tuple(args.image_size), args.layout, args.object_packs
    )
    print(" ".join(f"{split}: {n} queries" for split, n in counts.items()), f"-> {args.out} ({args.layout} layout)")
    return 0
