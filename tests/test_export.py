"""export-dataset on real simulated scenes, then a tiny HiFi-CS trained on it through the CLI."""

import json
import os
import re

import numpy as np
import pytest
from PIL import Image

from assets import SPLITS, get_asset
from grounding import dataset, load_grounder
from grounding.training import train, train_cli
from hifics_sim.cli import main as cli_main
from hifics_sim.export import EXPORT_FILE, SPLIT_SEED_BASE, ExportError, export_dataset, split_sizes
from scenes.language import FRAMES, frame_of

TINY_CFG = {
    "embed_dim": 32,
    "vision_cfg": {"image_size": 64, "layers": 3, "width": 32, "patch_size": 8, "head_width": 16},
    "text_cfg": {"context_length": 32, "vocab_size": 49408, "width": 32, "heads": 2, "layers": 2},
}


def test_export_four_scenes_then_train_and_predict(tmp_path):
    data = tmp_path / "data"
    argv = ["export-dataset", "--out", str(data), "--levels", "2", "--scenes", "4", "--image-size", "160", "120"]
    assert cli_main(argv) == 0
    assert split_sizes(4) == {"train": 2, "val": 1, "test": 1}
    records = {split: dataset.read_split(data, split) for split in ("train", "val", "test")}
    seeds = {split: {r.seed for r in recs} for split, recs in records.items()}
    assert seeds["train"] == {SPLIT_SEED_BASE["train"], SPLIT_SEED_BASE["train"] + 1}
    assert seeds["test"] == {SPLIT_SEED_BASE["test"]}
    # A novel object never appears in a training or validation image, not even as a distractor.
    for split in ("train", "val"):
        for scene_file in {(data / r.rgb_path).parent / "scene.json" for r in records[split]}:
            scene = json.loads(scene_file.read_text())
            assert {get_asset(obj["variant"]).split for obj in scene["objects"]} == {"seen"}, scene_file
        assert {r.split for r in records[split]} == {"seen"}
        # ... and no novel request frame in a query.
        assert {frame_of(r.text) for r in records[split]} <= set(FRAMES["seen"])
    for split in SPLITS[1:]:
        novel = dataset.read_split(data, f"test_{split}")
        assert {r.seed for r in novel} == {SPLIT_SEED_BASE["test"]}
        assert split in {r.split for r in novel}  # the scene's target, among distractors of every split
    first = records["train"][0]
    assert first.level == 2 and first.count == len(first.attributes) and first.text
    mask = dataset.load_mask(data / first.mask_path)
    assert mask.shape == (120, 160) and mask.any()
    assert np.load(data / first.depth_path).dtype == np.float32

    # resumable: a rerun renders nothing new and writes the same splits
    before = (data / "train.json").read_text()
    assert cli_main(argv) == 0
    assert (data / "train.json").read_text() == before

    config = tmp_path / "tiny.json"
    config.write_text(json.dumps(TINY_CFG))
    out = tmp_path / "run"
    train_argv = ["--data", str(data), "--out", str(out), "--arch", "hifics-export-tiny", "--model-config", str(config)]
    train_argv += ["--extract-layers", "0,1,2", "--reduce-dim", "16", "--input-size", "64", "--heads", "2"]
    train_argv += ["--ff-dim", "32", "--steps", "30", "--batch-size", "8", "--lr", "3e-3", "--warmup", "3"]
    train_argv += ["--no-progress", "--eval-splits", "test"]
    assert train_cli.main(train_argv) == 0
    losses = json.loads((out / "losses.json").read_text())
    assert np.mean(losses[-5:]) < np.mean(losses[:5])
    grounder = load_grounder("hifics", checkpoint=str(out / train.MODEL_FILE))
    rgb = dataset.load_rgb(data / first.rgb_path)
    predicted = grounder.predict(rgb, first.text)
    assert predicted.dtype == bool and predicted.shape == (120, 160)


def test_hifics_layout_reads_the_way_their_loader_does(tmp_path, monkeypatch):
    """The index where HiFi-CS's training config looks, read the way their VGDataLoader reads it."""
    data = tmp_path / "data"
    argv = ["export-dataset", "--out", str(data), "--levels", "1", "--scenes", "3", "--image-size", "96", "72"]
    assert cli_main([*argv, "--layout", "hifics"]) == 0
    scene_files = sorted(p for p in data.rglob("*") if p.is_file() and "scenes" in p.parts)
    stamps = [p.stat().st_mtime_ns for p in scene_files]
    # the native index of the same export: a resumed run that renders nothing
    assert cli_main(argv) == 0
    assert [p.stat().st_mtime_ns for p in scene_files] == stamps
    assert sorted(p for p in data.rglob("*") if p.is_file() and "scenes" in p.parts) == scene_files
    # the hifics index names the scene files, it copies none
    assert {p.suffix for p in data.rglob("*") if p.is_file() and "scenes" not in p.parts} == {".json"}

    monkeypatch.chdir(data)  # their loader opens paths relative to the current directory
    for split in ("train", "val", "test"):
        with open(f"./datasets/final_dataset/{split}/roborefit_{split}.json") as f:
            items = json.load(f)
        native = dataset.read_split(data, split)
        assert [item["num"] for item in items] == list(range(len(native)))
        # every native key and value kept, paths included (they are relative to the export root)
        assert [{k: v for k, v in item.items() if k != "num"} for item in items] == [r.to_json() for r in native]
        for item, record in zip(items, native, strict=True):
            rgb = Image.open("./" + "/" + item["rgb_path"].replace("\\", "/")).convert("RGB")
            mask = np.asarray(Image.open("./" + "/" + item["mask_path"].replace("\\", "/")).convert("L"))
            assert rgb.size == (96, 72) and mask.shape == (72, 96)
            assert set(np.unique(mask)) == {0, 255}  # white object on black
            assert np.array_equal(mask == 255, dataset.load_mask(data / record.mask_path))
            assert not os.path.isabs(item["rgb_path"]) and not os.path.isabs(item["mask_path"])


def test_five_view_export_is_the_envs_five_views(tmp_path):
    """--views 5: each scene from the env's five views, pixel for pixel; every record names its view."""
    from grounding.dataset import view_suffix
    from hifics_sim.env import HiFiCSGraspEnv
    from hifics_sim.views import VIEW_NAMES

    data = tmp_path / "data"
    argv = ["export-dataset", "--out", str(data), "--levels", "2", "--scenes", "3", "--image-size", "160", "120"]
    assert cli_main([*argv, "--views", "5"]) == 0
    train_records = dataset.read_split(data, "train")
    assert {r.view for r in train_records} == set(VIEW_NAMES)
    for split in ("train", "val"):
        assert {r.split for r in dataset.read_split(data, split)} == {"seen"}
    seed = SPLIT_SEED_BASE["train"]
    scene = json.loads((data / f"scenes/L2_S{seed}/scene.json").read_text())
    assert list(scene["views"]) == list(VIEW_NAMES[1:])
    env = HiFiCSGraspEnv(level=2, views=5, image_size=(160, 120))
    try:
        obs, info = env.reset(seed=seed)
        target = env.scene.target
    finally:
        env.close()
    for v, name in enumerate(VIEW_NAMES):
        folder = data / f"scenes/L2_S{seed}"
        assert np.array_equal(dataset.load_rgb(folder / f"rgb{view_suffix(name)}.png"), obs["rgb"][v]), name
        assert np.array_equal(np.load(folder / f"depth{view_suffix(name)}.npy"), obs["depth"][v]), name
        mask_file = folder / f"mask_{target}{view_suffix(name)}.png"
        assert mask_file.is_file() == bool(info["target_mask"][v].any())
        if mask_file.is_file():
            assert np.array_equal(dataset.load_mask(mask_file), info["target_mask"][v]), name
        view_records = [r for r in train_records if r.seed == seed and r.view == name]
        assert view_records and all(r.rgb_path.endswith(f"rgb{view_suffix(name)}.png") for r in view_records)
    # the same queries in every view: the ladder is the scene's, not the view's
    top_queries = {obj["index"]: obj["queries"] for obj in scene["objects"]}
    for name in VIEW_NAMES[1:]:
        for obj in scene["views"][name]:
            assert obj["index"] not in top_queries or obj["queries"] == top_queries[obj["index"]]

    # A one-view rerun reuses the five-view scenes and indexes the top views only.
    stamp = (data / f"scenes/L2_S{seed}/scene.json").stat().st_mtime_ns
    assert cli_main(argv) == 0
    assert (data / f"scenes/L2_S{seed}/scene.json").stat().st_mtime_ns == stamp
    assert {r.view for r in dataset.read_split(data, "train")} == {"top"}


def test_scenes_per_level(tmp_path):
    """--scenes takes one count per level; a scene exported with fewer views is rendered again."""
    data = tmp_path / "data"
    argv = ["export-dataset", "--out", str(data), "--levels", "1", "2", "--image-size", "96", "72"]
    assert cli_main([*argv, "--scenes", "3", "4"]) == 0
    train = dataset.read_split(data, "train")
    assert {(r.level, r.seed) for r in train} == {
        (1, SPLIT_SEED_BASE["train"]),
        (2, SPLIT_SEED_BASE["train"]),
        (2, SPLIT_SEED_BASE["train"] + 1),
    }
    assert {r.view for r in train} == {"top"}
    assert cli_main([*argv, "--scenes", "3", "4", "--views", "5"]) == 0
    assert {r.view for r in dataset.read_split(data, "train")} == {"top", "front", "back", "left", "right"}
    scene = json.loads((data / f"scenes/L1_S{SPLIT_SEED_BASE['train']}/scene.json").read_text())
    assert set(scene["views"]) == {"front", "back", "left", "right"}


def test_a_rerun_that_changes_pixels_is_refused(tmp_path, capsys):
    """export.json pins what changes a scene's files; a rerun that differs is refused, naming each option."""
    data = tmp_path / "data"
    argv = ["export-dataset", "--out", str(data), "--levels", "1", "--scenes", "3"]
    assert cli_main([*argv, "--image-size", "64", "48"]) == 0
    pinned = json.loads((data / EXPORT_FILE).read_text())
    assert pinned["image_size"] == [64, 48] and pinned["object_packs"] == []
    stamps = {p: p.stat().st_mtime_ns for p in data.glob("scenes/*/scene.json")}
    capsys.readouterr()
    assert cli_main([*argv, "--image-size", "96", "72"]) == 2
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and "Traceback" not in error  # one line, as the CLI prints a ValueError
    assert "image_size: [64, 48] -> [96, 72]" in error and "same options or choose a new --out folder" in error
    # the same options resume (the layout is not pinned), rendering nothing
    assert cli_main([*argv, "--image-size", "64", "48", "--layout", "hifics"]) == 0
    assert {p: p.stat().st_mtime_ns for p in data.glob("scenes/*/scene.json")} == stamps
    assert json.loads((data / EXPORT_FILE).read_text()) == pinned

    (data / EXPORT_FILE).write_text(json.dumps({**pinned, "object_packs": [{"name": "mine", "hash": "0123456789ab"}]}))
    with pytest.raises(ExportError, match=re.escape("object_packs: [{'name': 'mine', 'hash': '0123456789ab'}] -> []")):
        export_dataset(data, [1], 3, (64, 48))
    # A folder exported before export.json: its images tell its size.
    (data / EXPORT_FILE).unlink()
    with pytest.raises(ExportError, match=re.escape("image_size: [64, 48] -> [96, 72]")):
        export_dataset(data, [1], 3, (96, 72))
    assert not (data / EXPORT_FILE).exists()
    export_dataset(data, [1], 3, (64, 48))
    assert json.loads((data / EXPORT_FILE).read_text()) == pinned


def test_a_folder_that_holds_no_export_is_refused(tmp_path):
    folder = tmp_path / "photos"
    folder.mkdir()
    (folder / "holiday.jpg").write_bytes(b"not ours")
    message = f"output folder '{folder}' is not empty and holds no export"
    with pytest.raises(ExportError, match=re.escape(message) + ".*choose a new or empty --out folder"):
        export_dataset(folder, [1], 3, (64, 48))
    assert list(folder.iterdir()) == [folder / "holiday.jpg"]
