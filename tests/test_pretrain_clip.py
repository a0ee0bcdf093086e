"""pretrain-clip on real exported scenes: the contrastive mode, then the locked-image text-tower mode."""

import json
import re
from pathlib import Path

import numpy as np
import pytest
from safetensors.torch import load_file

from grounding.training.pretrain_clip import ObjectView, isolate, load_views, query_caption, scene_batch
from hifics_sim.cli import main as cli_main


@pytest.fixture(scope="module")
def level3_data(tmp_path_factory) -> Path:
    data = tmp_path_factory.mktemp("pretrain") / "data"
    argv = ["export-dataset", "--out", str(data), "--levels", "3", "--scenes", "4", "--image-size", "160", "120"]
    assert cli_main(argv) == 0
    return data


def _view(**attributes: str) -> ObjectView:
    attributes = {"category": "soda can", "name": "coke can", **attributes}
    return ObjectView(Path("scene"), 0, attributes, (0, 0, 1, 1), ("coke can", "coca cola"), ("soda can", "drink"))


def test_query_captions_are_benchmark_queries_with_size_synonyms_and_never_position():
    rng = np.random.default_rng(0)
    view = _view(color="red", shape="cylindrical", size="smaller", position="left")
    captions = [query_caption(view, rng) for _ in range(200)]
    assert all(c.endswith((".", "?")) for c in captions)
    for noun in ("coke can", "coca cola", "soda can", "drink"):  # every synonym of the name and category
        assert any(noun in c for c in captions), noun
    assert not any("left" in c for c in captions)
    assert 0.7 < np.mean(["smaller" in c for c in captions]) < 0.9


def test_scene_batches_hold_whole_scenes_up_to_the_batch_size():
    scenes = [np.arange(0, 5), np.arange(5, 8), np.arange(8, 14), np.arange(14, 16)]
    rng = np.random.default_rng(1)
    for _ in range(20):
        batch = scene_batch(scenes, 10, rng)
        assert 0 < len(batch) <= 10 and len(set(batch.tolist())) == len(batch)
        for scene in scenes:
            assert np.isin(scene, batch).all() or not np.isin(scene, batch).any()


def test_pretrain_then_tune_the_text_tower_on_a_locked_image_tower(level3_data, tmp_path, capsys):
    base = tmp_path / "clip"
    common = ["--data", str(level3_data), "--batch-size", "8", "--image-size", "64", "--threads", "1"]
    assert cli_main(["pretrain-clip", *common, "--out", str(base), "--steps", "3", "--warmup", "1"]) == 0
    assert len(load_views(level3_data, "train")) >= 8

    assert cli_main(["pretrain-clip", *common, "--out", str(tmp_path / "x"), "--lock-image"]) != 0
    assert "pass its weights with --init" in capsys.readouterr().err
    init = ["--init", str(base / "clip.safetensors")]
    wrong_size = ["pretrain-clip", *common, "--image-size", "96", "--out", str(tmp_path / "y"), *init, "--lock-image"]
    assert cli_main(wrong_size) != 0
    assert re.search(r"positional_embedding has shape .* --image-size 96 needs", capsys.readouterr().err)

    tuned = tmp_path / "lit"
    lit = ["pretrain-clip", *common, "--out", str(tuned), *init, "--lock-image", "--batch-by", "scene"]
    assert cli_main(lit) != 0 and "needs --batch-size >= " in capsys.readouterr().err
    lit += ["--batch-size", "24"]
    lit += ["--captions", "queries", "--steps", "4", "--warmup", "1", "--lr", "1e-3", "--checkpoint-every", "2"]
    assert cli_main(lit) == 0
    before, after = load_file(str(base / "clip.safetensors")), load_file(str(tuned / "clip.safetensors"))
    assert before.keys() == after.keys()
    changed = {k for k in before if not np.array_equal(before[k].numpy(), after[k].numpy())}
    assert changed and not any(k.startswith("visual.") for k in changed)  # the image tower is locked
    assert "token_embedding.weight" in changed
    report = json.loads((tuned / "pretrain_report.json").read_text())
    assert report["lock_image"] and report["steps"] == 4 and report["captions"] == "queries"
    same_category = report["val_same_category_top1"]
    assert same_category is None or 0.0 <= same_category <= 1.0

    # Resumable: the saved image features are reused and the run continues from its step.
    assert cli_main(lit) != 0 and "pass --resume" in capsys.readouterr().err
    assert (tuned / "locked_image_features.pt").is_file()
    assert cli_main([*lit, "--steps", "6", "--resume"]) == 0
    assert json.loads((tuned / "pretrain_report.json").read_text())["steps"] == 6


def test_every_exported_view_of_an_object_is_a_training_image(tmp_path):
    data = tmp_path / "data"
    argv = ["export-dataset", "--out", str(data), "--levels", "3", "--scenes", "3", "--views", "5"]
    assert cli_main([*argv, "--image-size", "160", "120"]) == 0
    top, every = load_views(data, "train"), load_views(data, "train", "all")
    assert {v.view for v in top} == {"top"} and {v.view for v in every} == {"top", "front", "back", "left", "right"}
    assert [v for v in every if v.view == "top"] == top
    assert len(every) > 3 * len(top)  # most objects stay in sight from the oblique views
    images = {v.view: isolate(v, 32) for v in every if v.index == every[0].index and v.scene_dir == every[0].scene_dir}
    assert len(images) > 1 and not np.array_equal(images["top"], next(i for k, i in images.items() if k != "top"))
    with pytest.raises(ValueError, match="views must be one of"):
        load_views(data, "train", "five")

    out = tmp_path / "clip"
    run = ["pretrain-clip", "--data", str(data), "--out", str(out), "--views", "all", "--batch-size", "8"]
    assert cli_main([*run, "--image-size", "64", "--threads", "1", "--steps", "2", "--warmup", "1"]) == 0
    report = json.loads((out / "pretrain_report.json").read_text())
    assert report["views"] == "all" and report["train_objects"] == len(every)
