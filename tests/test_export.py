"""export-dataset on real simulated scenes, then a tiny HiFi-CS trained on it through the CLI."""

import json

import numpy as np

from grounding import dataset, load_grounder, train
from hifics_sim.cli import main as cli_main
from hifics_sim.export import SPLIT_SEED_BASE, split_sizes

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
    assert train.main(train_argv) == 0
    losses = json.loads((out / "losses.json").read_text())
    assert np.mean(losses[-5:]) < np.mean(losses[:5])
    grounder = load_grounder("hifics", checkpoint=str(out / train.MODEL_FILE))
    rgb = dataset.load_rgb(data / first.rgb_path)
    predicted = grounder.predict(rgb, first.text)
    assert predicted.dtype == bool and predicted.shape == (120, 160)
