"""``hifics-sim export-dataset``: referring-segmentation data rendered from simulated scenes.

Layout of ``--out``::

    scenes/L{level}_S{seed}[_{objects}]/rgb.png, depth.npy, mask_{k}.png, scene.json   (one folder per scene)
        + rgb_{view}.png, depth_{view}.npy, mask_{k}_{view}.png for the oblique views (--views 5)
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
about with every query of its ladder (frames and synonyms drawn per object, from the ``seen``
phrasing only: a ``novel`` frame or synonym, ``scenes.language``, never occurs in an exported query,
so ``hifics-bench --phrasing novel`` tests wordings no model trained on the export has read). A scene folder
is complete once its ``scene.json`` exists; a rerun skips complete scenes (resumable), whatever
the layout, and rewrites the index of the layout asked for.

Views: ``--views 1`` (the default) renders the top view only (the ``observe`` pose). ``--views 5``
renders every scene from the env's five wrist-camera views (``hifics_sim.views.VIEW_NAMES``: top,
front, back, left, right), the arm teleported to each view's configuration exactly as
``HiFiCSGraspEnv(views=5)`` does, so the images are the env's at nominal conditions. The top view
keeps the files above; an oblique view's files carry its name (``rgb_front.png``, ``mask_3_front.png``).
Every record names its view (``GroundingRecord.view``); an object is asked about in each view where
it is visible, with the same queries (the ladder is the scene's, not the view's: position words
refer to the table as seen from behind the robot, in every view). ``scene.json`` keeps the top
view's objects under ``objects`` and the oblique views' under ``views``; a scene exported with fewer
views than asked for is rendered again.

``--scenes`` takes one count for every level, or one per level of ``--levels`` (more level-3 scenes:
``--levels 1 2 3 --scenes 100 100 300``).

Pinned options: a rerun adds to the scenes already there, so whatever changes a scene's files must
be the same for every run into one folder, or the export mixes images of two kinds. The first
export writes them to ``export.json``; a rerun that differs in any is refused, naming each, as
``hifics-bench --resume`` refuses another config. Pinned: ``image_size`` (every image's size), the
object catalog's content hash and each object pack's name and content hash, in order (they decide
which objects a seed's scene draws, so the same folder name would hold another scene), and
``format``, this module's version of a scene's files. Not pinned: ``views`` (a scene with fewer
views than asked for is rendered again whole, so its views always match), ``levels`` and
``scenes`` (they add scene folders, each a pure function of its level, seed and the pinned
options) and ``layout`` (it only picks the index files). A folder exported before ``export.json``
existed is resumed when its top-view images all have the size asked for (its catalog and packs
cannot be told from its files and are taken to be the current ones); a non-empty folder that holds
neither ``export.json`` nor ``scenes/`` is someone else's and is refused.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from grounding.dataset import view_suffix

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
EXPORT_FILE = "export.json"
EXPORT_FORMAT = 1  # bump when a change here changes what a scene folder holds: old folders then refuse to resume


class ExportError(ValueError):
    """An output folder the export would spoil (another export's options, someone else's files), said in words."""


def split_sizes(scenes: int) -> dict[str, int]:
    """Scenes per split for ``scenes`` per level (at least one each in val and test)."""
    val = max(1, round(scenes * SPLIT_FRACTIONS["val"]))
    test = max(1, round(scenes * SPLIT_FRACTIONS["test"]))
    return {"train": max(1, scenes - val - test), "val": val, "test": test}


VIEW_COUNTS = (1, 5)


def render_views(world, views: int, arm_q: dict | None = None) -> list:
    """The wrist camera's frames of the settled scene from the first ``views`` of ``VIEW_NAMES``.

    As ``HiFiCSGraspEnv._render_views`` at nominal conditions: the top view from ``observe``, then
    the arm teleported to each oblique view's configuration (``arm_q``: ``oblique_arm_configurations``
    of the robot-only model) for one kinematic pass and a render; the state is restored afterwards.
    """
    import mujoco

    from hifics_sim.robot import ARM_JOINTS
    from hifics_sim.views import VIEW_NAMES

    frames = [world.render_wrist()]
    if views == 1:
        return frames
    if arm_q is None:
        raise ValueError("oblique views need arm_q (oblique_arm_configurations)")
    saved = world.data.qpos.copy()
    arm_adr = [world.model.jnt_qposadr[world.model.joint(name).id] for name in ARM_JOINTS]
    try:
        for name in VIEW_NAMES[1:views]:
            world.data.qpos[arm_adr] = arm_q[name]
            mujoco.mj_kinematics(world.model, world.data)
            mujoco.mj_camlight(world.model, world.data)
            frames.append(world.render_wrist())
    finally:
        world.data.qpos[:] = saved
        mujoco.mj_forward(world.model, world.data)
    return frames


def _write_scene(world, scene, folder: Path, views: int = 1, arm_q: dict | None = None) -> dict:
    """Render one settled scene into ``folder`` from ``views`` views; returns its scene.json content."""
    from grounding.dataset import save_depth, save_mask, save_rgb
    from hifics_sim.views import VIEW_NAMES
    from scenes import AmbiguousTargetError, query_ladder

    ladders = {}
    for index in range(len(scene.objects)):
        try:
            # A distinct text seed per object: frames and synonyms vary across the data set.
            target = dataclasses.replace(scene, target=index)
            ladder = query_ladder(target, seed=scene.seed * 100 + index, phrasing="seen")
        except AmbiguousTargetError:
            ladder = []
        ladders[index] = [{"text": q.text, "attributes": dict(q.attributes), "count": q.count} for q in ladder]
    folder.mkdir(parents=True, exist_ok=True)
    per_view = {}
    for name, frame in zip(VIEW_NAMES[:views], render_views(world, views, arm_q), strict=True):
        suffix = view_suffix(name)
        save_rgb(folder / f"rgb{suffix}.png", frame.rgb)
        save_depth(folder / f"depth{suffix}.npy", frame.depth)
        objects = []
        for index, obj in enumerate(scene.objects):
            mask = frame.segmentation == index
            if not mask.any():
                continue
            save_mask(folder / f"mask_{index}{suffix}.png", mask)
            rows, cols = np.nonzero(mask)
            objects.append(
                {
                    "index": index,
                    "variant": obj.asset.variant,
                    "split": obj.asset.split,
                    "category": obj.asset.category,
                    "name": obj.asset.name,
                    "attributes": dict(obj.attributes),
                    "bbox": [int(cols.min()), int(rows.min()), int(cols.max()) + 1, int(rows.max()) + 1],
                    "queries": ladders[index],
                }
            )
        per_view[name] = objects
    record = {"level": scene.level, "seed": scene.seed, "target": scene.target, "objects": per_view.pop("top")}
    if per_view:
        record["views"] = per_view
    temporary = folder / "scene.json.tmp"
    temporary.write_text(json.dumps(record, indent=1))
    os.replace(temporary, folder / "scene.json")
    return record


def scene_views(scene: dict) -> list[str]:
    """The views a scene.json was rendered from, top first."""
    return ["top", *scene.get("views", {})]


def _records(folder_name: str, scene: dict, views: int = 1):
    from hifics_sim.views import VIEW_NAMES

    for view in VIEW_NAMES[:views]:
        objects = scene["objects"] if view == "top" else scene["views"][view]
        yield from _view_records(folder_name, scene, view, objects)


def _view_records(folder_name: str, scene: dict, view: str, objects: list):
    from grounding.dataset import GroundingRecord

    suffix = view_suffix(view)
    for obj in objects:
        for query in obj["queries"]:
            yield GroundingRecord(
                rgb_path=f"scenes/{folder_name}/rgb{suffix}.png",
                mask_path=f"scenes/{folder_name}/mask_{obj['index']}{suffix}.png",
                depth_path=f"scenes/{folder_name}/depth{suffix}.npy",
                text=query["text"],
                attributes=query["attributes"],
                count=query["count"],
                level=scene["level"],
                category=obj["category"],
                name=obj["name"],
                seed=scene["seed"],
                split=obj["split"],
                view=view,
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


def pinned_options(image_size: tuple[int, int], packs: Sequence) -> dict:
    """What ``export.json`` pins: the options that change a scene's files (see the module docstring)."""
    from assets.catalog import catalog_version

    return {
        "format": EXPORT_FORMAT,
        "image_size": [int(image_size[0]), int(image_size[1])],
        "catalog": catalog_version(),
        "object_packs": [{"name": pack.name, "hash": pack.content_hash} for pack in packs],
    }


def _legacy_options(out: Path) -> dict:
    """What the files of a folder exported before ``export.json`` tell of its pinned options: its image size."""
    from PIL import Image

    sizes = set()
    for path in (out / "scenes").glob("*/rgb.png"):
        with Image.open(path) as image:  # reads the header only
            sizes.add(image.size)
    if len(sizes) > 1:
        found = ", ".join(f"{w}x{h}" for w, h in sorted(sizes))
        raise ExportError(f"output folder {str(out)!r} already mixes image sizes ({found}); choose a new --out folder")
    return {"image_size": list(sizes.pop())} if sizes else {}


def check_output(out: Path, pinned: dict) -> None:
    """Refuse ``out`` unless it is empty or an export with the same ``pinned`` options; pin them there if new."""
    path = out / EXPORT_FILE
    if path.is_file():
        try:
            previous = json.loads(path.read_text())
        except json.JSONDecodeError as error:
            raise ExportError(
                f"{path} is not valid JSON ({error}); the file is damaged: choose a new --out folder"
            ) from error
        if not isinstance(previous, dict):
            raise ExportError(f"{path} must hold a JSON object of pinned options; choose a new --out folder")
    elif (out / "scenes").is_dir():
        previous = _legacy_options(out)
    elif any(out.iterdir()):
        raise ExportError(
            f"output folder {str(out)!r} is not empty and holds no export (no {EXPORT_FILE}, no scenes/); "
            "choose a new or empty --out folder"
        )
    else:
        previous = {}
    # A key the folder cannot tell (one from before export.json tells only its image size) is taken to match.
    differences = [
        f"{key}: {previous[key]!r} -> {value!r}" for key, value in pinned.items() if previous.get(key, value) != value
    ]
    if differences:
        raise ExportError(
            f"output folder {str(out)!r} was exported with other options ({'; '.join(differences)}): rerun with "
            "the same options or choose a new --out folder"
        )
    if not path.is_file():
        temporary = path.with_suffix(".json.tmp")
        temporary.write_text(json.dumps(pinned, indent=1) + "\n")
        os.replace(temporary, path)


def export_dataset(
    out: Path,
    levels: list[int],
    scenes: int | Sequence[int],
    image_size: tuple[int, int] = (640, 480),
    layout: str = "native",
    object_packs: Sequence[str | Path] | None = None,
    views: int = 1,
) -> dict[str, int]:
    """Render ``scenes`` scenes per level and split, index them in ``layout``; returns the records per split.

    ``scenes``: one count for every level, or one per level of ``levels``. ``views``: 1 (top view) or 5
    (the env's five views; every record names its view). ``object_packs``: asset-pack folders whose
    objects join the catalog's (None: ``$HIFICS_OBJECT_PACKS``); their splits apply, so a pack's novel
    objects stay out of train and val. ExportError if ``out`` holds an export with other pinned options
    (``image_size``, catalog, packs) or files that are not an export's."""
    from tqdm import tqdm

    from assets.packs import scene_objects
    from hifics_sim.robot import CameraConfig, SceneConfig
    from hifics_sim.views import oblique_arm_configurations
    from hifics_sim.world import TabletopWorld
    from scenes import sample_scene

    if layout not in LAYOUTS:
        raise ValueError(f"layout must be one of {LAYOUTS}, got {layout!r}")
    if views not in VIEW_COUNTS:
        raise ValueError(f"views must be one of {VIEW_COUNTS}, got {views!r}")
    per_level = [int(scenes)] * len(levels) if isinstance(scenes, (int, np.integer)) else [int(n) for n in scenes]
    if len(per_level) != len(levels):
        raise ValueError(f"scenes must be one count or one per level ({len(levels)}), got {list(per_level)}")
    if min(per_level) < 3:
        raise ValueError(f"scenes must be >= 3 per level (one each for train, val and test), got {per_level}")
    assets, packs = scene_objects(object_packs)
    out.mkdir(parents=True, exist_ok=True)
    if not os.access(out, os.W_OK):
        raise OSError(f"output folder {out} is not writable")
    check_output(out, pinned_options(image_size, packs))
    seed_base = {split: SPLIT_SEED_BASE[split.partition("_")[0]] for split in OBJECT_SPLITS}
    jobs = []
    for split in OBJECT_SPLITS:
        for level, count in zip(levels, per_level, strict=True):
            sizes = split_sizes(count)
            n = sizes.get(split, sizes["test"])
            jobs.extend((split, level, seed_base[split] + index) for index in range(n))
    world = None
    arm_q = None
    by_split: dict[str, list] = {split: [] for split in OBJECT_SPLITS}
    try:
        for split, level, seed in tqdm(jobs, desc="export-dataset", unit="scene"):
            objects = OBJECT_SPLITS[split]
            folder_name = f"L{level}_S{seed}" if objects == "seen" else f"L{level}_S{seed}_{objects}"
            folder = out / "scenes" / folder_name
            done = folder / "scene.json"
            record = json.loads(done.read_text()) if done.is_file() else None
            if record is None or len(scene_views(record)) < views:
                if world is None:
                    width, height = image_size
                    config = SceneConfig(camera=CameraConfig(width=width, height=height))
                    world = TabletopWorld(config, object_assets=assets)
                if views > 1 and arm_q is None:
                    # IK on the robot-only model, as the env does (the full one carries every parked object).
                    robot = world.robot_model
                    arm_q = oblique_arm_configurations(robot, robot.key("observe").qpos.copy())
                scene = sample_scene(level, seed, objects=objects, world=world)
                record = _write_scene(world, scene, folder, views, arm_q)
            by_split[split].extend(_records(folder_name, record, views))
    finally:
        if world is not None:
            world.close()
    for split, records in by_split.items():
        _write_index(records, out, split, layout)
    return {split: len(records) for split, records in by_split.items()}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from hifics_sim.argtypes import add_object_pack_option

    parser.add_argument(
        "--out",
        required=True,
        type=Path,
        help="output folder (created; a rerun with the same --image-size and object packs resumes it)",
    )
    parser.add_argument(
        "--levels", type=int, nargs="+", default=[1, 2, 3], choices=(1, 2, 3), help="levels (default 1 2 3)"
    )
    parser.add_argument(
        "--scenes",
        type=int,
        nargs="+",
        default=[100],
        help="scenes per level (one count, or one per level of --levels), split 80/10/10 into train/val/test"
        " (seen objects), plus as many test scenes again per novel object split (default 100)",
    )
    parser.add_argument(
        "--views",
        type=int,
        choices=VIEW_COUNTS,
        default=1,
        help="wrist-camera views per scene: 1 (top) or 5 (top, front, back, left, right, as the env's views=5;"
        " default 1)",
    )
    parser.add_argument(
        "--image-size", type=int, nargs=2, default=(640, 480), metavar=("W", "H"), help="image size (default 640 480)"
    )
    parser.add_argument(
        "--layout",
        choices=LAYOUTS,
        default="native",
        help="index format: native (train.json ...) or hifics (datasets/final_dataset/<split>/roborefit_<split>.json, "
        "for the HiFi-CS repository's training.py run from --out; default native)",
    )
    add_object_pack_option(parser)


def run(args: argparse.Namespace) -> int:
    scenes = list(args.scenes)
    if len(scenes) not in (1, len(args.levels)):
        raise ValueError(f"--scenes takes one count or one per level ({len(args.levels)}), got {scenes}")
    if min(scenes) < 3:
        raise ValueError(f"--scenes must be >= 3 (one each for train, val and test), got {scenes}")
    counts = export_dataset(
        args.out,
        list(args.levels),
        scenes[0] if len(scenes) == 1 else scenes,
        tuple(args.image_size),
        args.layout,
        args.object_packs,
        args.views,
    )
    print(" ".join(f"{split}: {n} queries" for split, n in counts.items()), f"-> {args.out} ({args.layout} layout)")
    return 0
