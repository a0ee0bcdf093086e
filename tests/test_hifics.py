"""HiFi-CS on a tiny random-init open_clip ViT: architecture, training, checkpoints and the Grounder wrapper."""

from __future__ import annotations

import contextlib
import dataclasses
import json
import shutil

import numpy as np
import pytest
import torch

from grounding import dataset, evaluate, load_grounder
from grounding.hifics import HiFiCS, HiFiCSGrounder, probabilities_at_image_size
from grounding.training import train, train_cli
from grounding.training.features import build_feature_cache
from grounding.training.recolour import recolour_split
from grounding.training.train import TrainSettings, train_decoder

ARCH = "hifics-test-tiny"
TINY_CFG = {
    "embed_dim": 32,
    "vision_cfg": {"image_size": 64, "layers": 4, "width": 32, "patch_size": 8, "head_width": 16},
    "text_cfg": {"context_length": 16, "vocab_size": 49408, "width": 32, "heads": 2, "layers": 2},
}
LAYERS = (1, 2, 3)
DECODER = {"input_size": 64, "n_heads": 2, "ff_dim": 64}
COLORS = {"red": (210, 40, 40), "green": (40, 170, 60), "blue": (50, 80, 220), "yellow": (220, 200, 40)}
IMAGE_SHAPE = (48, 64)  # not the model's square input: exercises the resize both ways


@pytest.fixture(autouse=True, scope="module")
def _one_torch_thread():
    # The tiny model gains nothing from intra-op threads, and on a shared CPU they stall each other.
    previous = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(previous)


def _tiny_model(seed: int = 0) -> HiFiCS:
    return HiFiCS.from_open_clip(ARCH, None, LAYERS, 16, model_cfg=TINY_CFG, seed=seed, **DECODER)


def _draw_scene(rng: np.random.Generator):
    """Two shapes (square or disc) on grey, one per half; returns the image and (mask, query, attributes) of each."""
    height, width = IMAGE_SHAPE
    rgb = np.full((height, width, 3), 128, np.uint8)
    rows, cols = np.mgrid[:height, :width]
    targets = []
    for side, color in zip(("left", "right"), rng.choice(list(COLORS), size=2, replace=False), strict=True):
        kind = str(rng.choice(["square", "disc"]))
        cx = rng.integers(10, width // 2 - 10) + (width // 2 if side == "right" else 0)
        cy, r = rng.integers(12, height - 12), rng.integers(6, 10)
        if kind == "square":
            mask = (np.abs(rows - cy) <= r) & (np.abs(cols - cx) <= r)
        else:
            mask = (rows - cy) ** 2 + (cols - cx) ** 2 <= r * r
        rgb[mask] = COLORS[color]
        targets.append(
            (mask, f"the {color} {kind} on the {side}", {"name": kind, "color": str(color), "position": side})
        )
    return rgb, targets


@pytest.fixture(scope="module")
def data_dir(tmp_path_factory):
    """A synthetic export: 4 training scenes (2 queries each), 2 val and 2 test scenes."""
    root = tmp_path_factory.mktemp("toy_export")
    rng = np.random.default_rng(7)
    for split, n_scenes, first_seed in (("train", 4, 0), ("val", 2, 100), ("test", 2, 200)):
        records = []
        (root / split).mkdir()
        for seed in range(first_seed, first_seed + n_scenes):
            rgb, targets = _draw_scene(rng)
            dataset.save_rgb(root / f"{split}/{seed:05d}_rgb.png", rgb)
            for index, (mask, text, attributes) in enumerate(targets[: 2 if split == "train" else 1]):
                mask_path = f"{split}/{seed:05d}_{index}_mask.png"
                dataset.save_mask(root / mask_path, mask)
                records.append(
                    dataset.GroundingRecord(
                        f"{split}/{seed:05d}_rgb.png",
                        mask_path,
                        text,
                        attributes=attributes,
                        count=3,
                        level=1,
                        seed=seed,
                    )
                )
        dataset.write_split(records, root, split)
    return root


def test_frozen_backbone_and_shapes():
    model = _tiny_model()
    assert not any(p.requires_grad for p in model.clip.parameters())
    assert all(p.requires_grad for p in model.decoder.parameters())
    model.train()
    assert not model.clip.training and model.decoder.training
    images = model.preprocess([np.zeros((*IMAGE_SHAPE, 3), np.uint8), np.full((64, 64, 3), 255, np.uint8)])
    assert images.shape == (2, 3, 64, 64)
    activations = model.encode_image(images)
    assert activations.shape == (2, len(LAYERS), 1 + 8 * 8, 32)
    assert model.encode_text(["a", "the red disc"]).shape == (2, 32)
    assert model(images, ["a", "b"]).shape == (2, 1, 64, 64)


def test_film_conditions_every_decoder_block():
    """Block i's input is alpha_i(Q) * (P_i + T_{i-1}(D_{i-1})) + beta_i(Q), so the text reaches every block."""
    model = _tiny_model().eval()
    decoder = model.decoder
    images = model.preprocess([np.random.default_rng(0).integers(0, 255, (*IMAGE_SHAPE, 3), dtype=np.uint8)])
    activations = model.encode_image(images)
    captured: dict[str, list] = {}

    def record(key):
        def hook(module, inputs, output):
            captured.setdefault(key, []).append((inputs[0].detach(), output.detach()))

        return hook

    handles = [block.register_forward_hook(record(f"block{i}")) for i, block in enumerate(decoder.blocks)]
    with torch.no_grad():
        for query in ("the red square on the left", "the blue disc on the right"):
            text = model.encode_text([query])
            model.decode(activations, text)
            previous = None
            for i, (reduce, film) in enumerate(zip(decoder.reduces, decoder.films, strict=True)):
                projection = reduce(activations[:, len(LAYERS) - 1 - i])
                fused = projection if previous is None else projection + previous
                block_input, block_output = captured[f"block{i}"][-1]
                torch.testing.assert_close(block_input, film.alpha(text)[:, None] * fused + film.beta(text)[:, None])
                previous = block_output
    for handle in handles:
        handle.remove()
    for i in range(len(LAYERS)):
        (input_a, output_a), (input_b, output_b) = captured[f"block{i}"]
        assert not torch.allclose(input_a, input_b) and not torch.allclose(output_a, output_b), f"block {i}"


class _InterruptedCache:
    """A feature cache whose ``calls``-th batch raises KeyboardInterrupt, as a user's Ctrl-C would."""

    def __init__(self, cache, calls: int):
        self.cache, self.calls = cache, calls

    def __len__(self):
        return len(self.cache)

    def __getattr__(self, name):  # text_strings, text_of: what a run that tunes the text tower reads
        return getattr(self.cache, name)

    def batch(self, indices, device="cpu", with_inputs=True, with_text_states=False):
        self.calls -= 1
        if self.calls == 0:
            raise KeyboardInterrupt
        return self.cache.batch(indices, device, with_inputs, with_text_states)


def test_feature_cache_never_deletes_a_users_folder_and_replaces_a_stale_cache_whole(data_dir, tmp_path):
    users = tmp_path / "thesis"
    (users / "chapter1.tex").parent.mkdir()
    (users / "chapter1.tex").write_text("years of work")
    with pytest.raises(OSError, match="not empty and was not made by hifics-sim"):
        build_feature_cache(_tiny_model(), data_dir, "train", users, progress=False)
    assert sorted(p.name for p in users.iterdir()) == ["chapter1.tex"]
    cache_dir = tmp_path / "cache"
    build_feature_cache(_tiny_model(seed=0), data_dir, "train", cache_dir, progress=False)
    (cache_dir / "stale-extra.npy").write_text("left by the old cache")
    # Another seed is another image tower: the cache is rebuilt and swapped in, nothing stale kept.
    rebuilt = build_feature_cache(_tiny_model(seed=1), data_dir, "train", cache_dir, progress=False)
    assert len(rebuilt) == 8 and not (cache_dir / "stale-extra.npy").exists()
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []  # no staging folder left


def test_training_keeps_backbone_and_resume_reproduces(data_dir, tmp_path):
    model = _tiny_model()
    backbone_before = {k: v.clone() for k, v in model.clip.state_dict().items()}
    decoder_before = {k: v.clone() for k, v in model.decoder.state_dict().items()}
    cache = build_feature_cache(model, data_dir, "train", tmp_path / "cache", progress=False)
    assert len(cache) == 8 and cache.images.shape[0] == 4  # activations once per image, not per query
    assert cache.texts.shape[0] == len({r.text for r in dataset.read_split(data_dir, "train")})
    assert (
        build_feature_cache(model, data_dir, "train", tmp_path / "cache", progress=False).images.filename
        == cache.images.filename
    )

    settings = TrainSettings(steps=30, batch_size=4, lr=3e-3, warmup=3, save_every=10)
    losses = train_decoder(model, cache, settings, tmp_path / "straight.pt", progress=False)
    assert len(losses) == 30 and np.mean(losses[-5:]) < 0.8 * np.mean(losses[:5])
    for key, value in model.clip.state_dict().items():
        assert torch.equal(value, backbone_before[key]), f"backbone tensor {key} changed"
    assert any(not torch.equal(v, decoder_before[k]) for k, v in model.decoder.state_dict().items())

    with pytest.raises(KeyboardInterrupt):  # Ctrl-C during the 13th step; the last checkpoint is the 10th step's
        train_decoder(_tiny_model(), _InterruptedCache(cache, 13), settings, tmp_path / "split.pt", progress=False)
    resumed = _tiny_model()
    resumed_losses = train_decoder(resumed, cache, settings, tmp_path / "split.pt", resume=True, progress=False)
    assert resumed_losses == losses
    for key, value in resumed.decoder.state_dict().items():
        torch.testing.assert_close(value, model.decoder.state_dict()[key], rtol=0, atol=0)
    with pytest.raises(ValueError, match="training settings differ"):
        train_decoder(
            _tiny_model(), cache, TrainSettings(steps=40, lr=1e-4), tmp_path / "split.pt", resume=True, progress=False
        )


def test_tuning_the_text_tower_changes_it_alone_resumes_exactly_and_is_saved(data_dir, tmp_path):
    model = _tiny_model()
    image_before = model.image_fingerprint()
    text_before = {k: v.clone() for k, v in model.clip.state_dict().items() if not k.startswith("visual.")}
    cache = build_feature_cache(model, data_dir, "train", tmp_path / "cache", progress=False)
    settings = TrainSettings(steps=12, batch_size=4, lr=3e-3, warmup=2, save_every=4, text_lr=1e-3)
    losses = train_decoder(model, cache, settings, tmp_path / "straight.pt", progress=False)
    assert model.image_fingerprint() == image_before
    changed = [k for k, v in model.clip.state_dict().items() if k in text_before and not torch.equal(v, text_before[k])]
    assert "text_projection" in changed and "token_embedding.weight" in changed
    assert not any(p.requires_grad for p in model.clip.parameters())  # frozen again once trained

    with pytest.raises(KeyboardInterrupt):  # the last checkpoint is step 8's
        train_decoder(_tiny_model(), _InterruptedCache(cache, 10), settings, tmp_path / "split.pt", progress=False)
    resumed = _tiny_model()
    assert train_decoder(resumed, cache, settings, tmp_path / "split.pt", resume=True, progress=False) == losses
    for key, value in model.clip.state_dict().items():
        torch.testing.assert_close(resumed.clip.state_dict()[key], value, rtol=0, atol=0)

    loaded = HiFiCS.load(model.save(tmp_path / "tuned.safetensors", include_backbone=True))
    texts = ["the red disc on the left", "the red disc on the right"]
    torch.testing.assert_close(loaded.encode_text(texts), model.encode_text(texts), rtol=0, atol=0)
    # The cache's embeddings are of the tower as it was: its text features are recomputed, its images kept.
    assert build_feature_cache(loaded, data_dir, "train", tmp_path / "cache", progress=False).texts.tobytes() != (
        cache.texts.tobytes()
    )

    bare = dataclasses.replace(cache, text_strings=None)
    with pytest.raises(ValueError, match="text_lr needs a cache built by build_feature_cache"):
        train_decoder(_tiny_model(), bare, settings, tmp_path / "bare.pt", progress=False)
    with pytest.raises(ValueError, match="text_lr must be >= 0"):
        TrainSettings(text_lr=-1.0)


def test_train_and_eval_cli_then_predict(data_dir, tmp_path):
    config_file = tmp_path / f"{ARCH}.json"
    config_file.write_text(json.dumps(TINY_CFG))
    out = tmp_path / "run"
    argv = ["--data", str(data_dir), "--out", str(out), "--arch", ARCH, "--model-config", str(config_file)]
    argv += ["--extract-layers", "1,2,3", "--reduce-dim", "16", "--input-size", "64", "--heads", "2", "--ff-dim", "64"]
    argv += [
        "--steps",
        "30",
        "--batch-size",
        "4",
        "--lr",
        "3e-3",
        "--warmup",
        "3",
        "--save-every",
        "10",
        "--no-progress",
    ]
    assert train_cli.main(argv) == 0
    losses = json.loads((out / "losses.json").read_text())
    assert len(losses) == 30 and np.mean(losses[-5:]) < np.mean(losses[:5])
    for split in ("val", "test"):
        scores = json.loads((out / f"eval_{split}.json").read_text())["scores"]
        assert 0.0 <= scores["miou"] <= 1.0 and set(scores["precision"]) == {"50", "60", "70", "80", "90"}
    with pytest.raises(ValueError, match="already holds a training run"):
        train_cli.main(argv)
    longer = [("35" if a == "30" else a) for a in argv]  # --steps 30 -> 35
    assert train_cli.main(longer + ["--resume"]) == 0
    assert len(json.loads((out / "losses.json").read_text())) == 35

    grounder = load_grounder("hifics", checkpoint=str(out / train.MODEL_FILE))
    rgb = dataset.load_rgb(data_dir / "test/00200_rgb.png")
    mask = grounder.predict(rgb, "the red square on the left")
    assert mask.dtype == bool and mask.shape == IMAGE_SHAPE
    masks = grounder.predict_batch([rgb, rgb[:40, :50].copy()], ["a", "b"])
    assert [m.shape for m in masks] == [IMAGE_SHAPE, (40, 50)]
    probability = grounder.predict_proba_batch([rgb], ["a"])[0]
    assert np.array_equal(masks[0], grounder.predict(rgb, "a")) and np.array_equal(probability > 0.5, masks[0])

    report = tmp_path / "eval.json"
    args = ["--data", str(data_dir), "--split", "val", "--arg", f"checkpoint={out / train.MODEL_FILE}"]
    assert evaluate.main(args + ["--out", str(report), "--no-progress"]) == 0
    assert json.loads(report.read_text())["scores"]["n"] == 2


def test_save_load_round_trip(tmp_path):
    model = _tiny_model(seed=3).eval()
    images = model.preprocess([np.random.default_rng(1).integers(0, 255, (*IMAGE_SHAPE, 3), dtype=np.uint8)])
    with torch.no_grad():
        expected = model(images, ["the green disc"])
        path = model.save(tmp_path / "m.safetensors", include_backbone=True)
        loaded = HiFiCS.load(path).eval()
        assert loaded.config == model.config
        torch.testing.assert_close(loaded(images, ["the green disc"]), expected, rtol=0, atol=0)
        half = HiFiCS.load(model.save(tmp_path / "h.safetensors", include_backbone=True, half=True)).eval()
        torch.testing.assert_close(half(images, ["the green disc"]), expected, rtol=0.05, atol=0.05)
    assert (tmp_path / "h.safetensors").stat().st_size < 0.6 * path.stat().st_size
    with pytest.raises(ValueError, match="include_backbone=True"):
        model.save(tmp_path / "no_backbone.safetensors")
    with pytest.raises(ValueError, match="must end in .safetensors"):
        model.save(tmp_path / "m.pt", include_backbone=True)
    assert isinstance(HiFiCSGrounder.from_checkpoint(path, num_threads=torch.get_num_threads()), HiFiCSGrounder)


def test_weight_source_errors_name_arch_and_tag(tmp_path):
    with pytest.raises(
        ValueError, match=r"pretrained='no-such-tag' for arch 'ViT-B-16' is neither an open_clip tag \(known: .*openai"
    ):
        HiFiCS.from_open_clip("ViT-B-16", "no-such-tag")
    with pytest.raises(ValueError, match="nor an existing checkpoint file"):
        HiFiCS.from_open_clip(ARCH, str(tmp_path / "missing.safetensors"), LAYERS, model_cfg=TINY_CFG, **DECODER)
    with pytest.raises(ValueError, match="open_clip has no architecture 'ViT-Nope'"):
        HiFiCS.from_open_clip("ViT-Nope")
    with pytest.raises(ValueError, match=r"extract_layers must be increasing 0-based block indices in \[0, 3\]"):
        HiFiCS.from_open_clip(ARCH, None, (1, 3, 5), model_cfg=TINY_CFG, **DECODER)
    with pytest.raises(ValueError, match="different config named"):
        HiFiCS.from_open_clip(ARCH, None, LAYERS, model_cfg={**TINY_CFG, "embed_dim": 16}, **DECODER)
    with pytest.raises(ValueError, match="multiple of the patch size"):
        HiFiCS.from_open_clip(ARCH, None, LAYERS, model_cfg=TINY_CFG, input_size=60)


def test_dataset_batches_with_torch_dataloader(data_dir):
    loader = torch.utils.data.DataLoader(dataset.GroundingDataset(data_dir, "train"), batch_size=3)
    batch = next(iter(loader))
    assert batch["rgb"].shape == (3, *IMAGE_SHAPE, 3) and batch["mask"].dtype == torch.bool
    assert len(batch["text"]) == 3


def test_film_once_ablation_conditions_only_the_first_block():
    model = HiFiCS.from_open_clip(ARCH, None, LAYERS, 16, model_cfg=TINY_CFG, film_all_blocks=False, **DECODER).eval()
    decoder = model.decoder
    assert len(decoder.films) == 1
    images = model.preprocess([np.random.default_rng(1).integers(0, 255, (*IMAGE_SHAPE, 3), dtype=np.uint8)])
    activations = model.encode_image(images)
    inputs: dict[int, list] = {}
    handles = [
        block.register_forward_hook(lambda module, args, out, i=i: inputs.setdefault(i, []).append(args[0].detach()))
        for i, block in enumerate(decoder.blocks)
    ]
    with torch.no_grad():
        texts = [model.encode_text([q]) for q in ("the red square", "the blue disc")]
        for text in texts:
            model.decode(activations, text)
    for handle in handles:
        handle.remove()
    film = decoder.films[0]
    fused = decoder.reduces[0](activations[:, len(LAYERS) - 1])
    for text, first_input in zip(texts, inputs[0], strict=True):
        torch.testing.assert_close(first_input, film.alpha(text)[:, None] * fused + film.beta(text)[:, None])
    # the text still reaches later blocks, but only through the first block's output
    assert not torch.allclose(inputs[1][0], inputs[1][1])


def test_complex_upsample_gives_full_resolution_logits():
    model = HiFiCS.from_open_clip(ARCH, None, LAYERS, 16, model_cfg=TINY_CFG, complex_upsample=True, **DECODER).eval()
    images = model.preprocess([np.zeros((*IMAGE_SHAPE, 3), dtype=np.uint8)])
    with torch.no_grad():
        logits = model.decode(model.encode_image(images), model.encode_text(["the red square"]))
    assert logits.shape == (1, 1, 64, 64)
    assert model.config.complex_upsample


def _guided_model(seed: int = 0) -> HiFiCS:
    return HiFiCS.from_open_clip(
        ARCH, None, LAYERS, 16, model_cfg=TINY_CFG, seed=seed, complex_upsample=True, image_guided=True, **DECODER
    )


def test_image_guided_decoder_takes_edges_from_the_pixels(data_dir, tmp_path):
    model = _guided_model().eval()
    rng = np.random.default_rng(2)
    rgbs = [rng.integers(0, 255, (*IMAGE_SHAPE, 3), dtype=np.uint8) for _ in range(2)]
    images = model.preprocess(rgbs)
    with torch.no_grad():
        activations, text = model.encode_image(images[:1]), model.encode_text(["the red square"])
        logits = model.decode(activations, text, images[:1])
        other_pixels = model.decode(activations, text, images[1:])
    assert logits.shape == (1, 1, 64, 64)
    assert not torch.allclose(logits, other_pixels)  # same features, other pixels: other edges
    with pytest.raises(ValueError, match="image_guided: pass the preprocessed images"):
        model.decode(activations, text)
    with pytest.raises(ValueError, match="set complex_upsample too"):
        HiFiCS.from_open_clip(ARCH, None, LAYERS, 16, model_cfg=TINY_CFG, image_guided=True, **DECODER)

    cache = build_feature_cache(model, data_dir, "train", tmp_path / "cache", progress=False)
    first_image = dataset.load_rgb(data_dir / dataset.read_split(data_dir, "train")[0].rgb_path)
    cached_input = torch.from_numpy(np.array(cache.inputs[0])).float()
    torch.testing.assert_close(cached_input, model.preprocess([first_image])[0], rtol=0, atol=2e-2)
    settings = TrainSettings(steps=30, batch_size=4, lr=3e-3, warmup=3)
    losses = train_decoder(model, cache, settings, tmp_path / "s.pt", progress=False)
    assert np.mean(losses[-5:]) < 0.8 * np.mean(losses[:5])
    model.eval()
    loaded = HiFiCS.load(model.save(tmp_path / "guided.safetensors", include_backbone=True)).eval()
    assert loaded.config.image_guided
    with torch.no_grad():
        torch.testing.assert_close(loaded(images, ["a", "b"]), model(images, ["a", "b"]), rtol=0, atol=0)


def test_inference_gives_the_fused_attention_paths_logits_and_leaves_its_switch_as_it_was(monkeypatch):
    # For speed, inference runs the decoder blocks' attention through SDPA rather than torch's fused
    # inference path; the logits must stay those of the fused path, to float rounding.
    model = _guided_model(seed=3).eval()
    rng = np.random.default_rng(4)
    images = model.preprocess([rng.integers(0, 255, (*IMAGE_SHAPE, 3), dtype=np.uint8) for _ in range(2)])
    texts = ["the red square", "the blue disc on the left"]
    with torch.inference_mode():
        logits = model(images, texts)
        assert torch.backends.mha.get_fastpath_enabled()
        monkeypatch.setattr("grounding.film._attention_by_sdpa", contextlib.nullcontext)
        fused = model(images, texts)
    assert logits.is_contiguous()
    torch.testing.assert_close(logits, fused, rtol=0, atol=1e-4)
    assert not torch.equal(logits[0], logits[1])


def test_cache_shares_a_mask_between_an_image_and_its_recoloured_copy(data_dir, tmp_path):
    copy = tmp_path / "export"
    shutil.copytree(data_dir, copy)
    images, added = recolour_split(copy, "train", "train_recoloured", seed=1)
    records = dataset.read_split(copy, "train_recoloured")
    assert images > 0 and added > 0
    cache = build_feature_cache(_tiny_model(), copy, "train_recoloured", tmp_path / "cache", progress=False)
    assert len(cache) == len(records) and cache.masks.shape[0] == len({r.mask_path for r in records})
    assert cache.images.shape[0] == len({r.rgb_path for r in records})
    original = next(i for i, r in enumerate(records) if r.mask_path == records[-1].mask_path)
    batch = cache.batch(np.array([original, len(records) - 1]))
    assert torch.equal(batch.targets[0], batch.targets[1]) and not torch.equal(batch.inputs[0], batch.inputs[1])


def test_cache_keeps_each_mask_once(data_dir, tmp_path):
    records = dataset.read_split(data_dir, "train")
    rephrased = [dataclasses.replace(r, text=r.text.replace("the ", "that ", 1)) for r in records]
    dataset.write_split(records + rephrased, data_dir, "rephrased")
    cache = build_feature_cache(_tiny_model(), data_dir, "rephrased", tmp_path / "cache", progress=False)
    assert len(cache) == 2 * len(records) and cache.masks.shape[0] == len(records)
    batch = cache.batch(np.array([0, len(records)]))
    assert torch.equal(batch.targets[0], batch.targets[1]) and not torch.equal(batch.texts[0], batch.texts[1])
    assert batch.inputs.shape == (2, 3, 64, 64) and cache.batch(np.array([0]), with_inputs=False).inputs is None
    expected = dataset.load_mask(data_dir / records[0].mask_path)
    assert (batch.targets[0, 0] > 0.5).float().mean() == pytest.approx(expected.mean(), abs=0.02)


def test_cache_recomputes_only_the_text_features_when_only_the_text_tower_changed(data_dir, tmp_path):
    model = _tiny_model()
    cache_dir = tmp_path / "cache"
    before = build_feature_cache(model, data_dir, "train", cache_dir, progress=False)
    images_written = (cache_dir / "images.npy").stat().st_mtime_ns
    old_texts = np.array(before.texts)
    with torch.no_grad():
        model.clip.token_embedding.weight.add_(0.5 * torch.randn_like(model.clip.token_embedding.weight))
    after = build_feature_cache(model, data_dir, "train", cache_dir, progress=False)
    assert (cache_dir / "images.npy").stat().st_mtime_ns == images_written
    assert not np.allclose(after.texts, old_texts)
    record = dataset.read_split(data_dir, "train")[0]
    np.testing.assert_allclose(after.texts[after.text_of[0]], model.encode_text([record.text])[0], atol=1e-5)
    with torch.no_grad():  # an image-tower change invalidates the activations: the cache is rebuilt
        model.clip.visual.conv1.weight.mul_(1.5)
    build_feature_cache(model, data_dir, "train", cache_dir, progress=False)
    assert (cache_dir / "images.npy").stat().st_mtime_ns != images_written


def test_init_decoder_copies_the_tensors_both_decoders_share(tmp_path):
    plain = HiFiCS.from_open_clip(ARCH, None, LAYERS, 16, model_cfg=TINY_CFG, seed=5, complex_upsample=True, **DECODER)
    path = plain.save(tmp_path / "plain.safetensors", include_backbone=True)
    guided = _guided_model(seed=5)
    with torch.no_grad():
        for parameter in guided.decoder.parameters():
            parameter.add_(1.0)  # so that a copied tensor cannot equal the source by a shared seed
    fresh = train.init_decoder_from(guided, path)
    assert fresh and all(name.startswith("refine.") for name in fresh)
    source = plain.decoder.state_dict()
    for name, value in guided.decoder.state_dict().items():
        if name not in fresh:
            assert torch.equal(value, source[name]), name
    other_backbone = _guided_model(seed=6)
    with pytest.raises(ValueError, match="image tower's weights differ"):
        train.init_decoder_from(other_backbone, path)


def test_init_decoder_widens_the_block_mlps_and_starts_from_the_narrow_decoders_masks(tmp_path):
    narrow = _tiny_model(seed=4)
    with torch.no_grad():
        for parameter in narrow.decoder.parameters():
            parameter.add_(0.05 * torch.randn_like(parameter))  # trained-looking, not the shared seed's init
    path = narrow.save(tmp_path / "narrow.safetensors", include_backbone=True)
    wide = HiFiCS.from_open_clip(ARCH, None, LAYERS, 16, model_cfg=TINY_CFG, seed=4, **{**DECODER, "ff_dim": 160})
    assert train.init_decoder_from(wide, path) == []
    narrow.eval(), wide.eval()
    images = wide.preprocess([np.full((*IMAGE_SHAPE, 3), 90, np.uint8)] * 2)
    texts = ["the red square", "the blue square on the left"]
    with torch.no_grad():
        torch.testing.assert_close(wide(images, texts), narrow(images, texts), rtol=1e-5, atol=1e-5)
    block = wide.decoder.blocks[0]
    assert block.linear1.weight.shape == (160, wide.config.reduce_dim)
    assert block.linear1.weight[64:].abs().sum() > 0  # the new hidden units are alive, their outputs at zero
    assert block.linear2.weight[:, 64:].abs().sum() == 0
    with pytest.raises(ValueError, match="ff_dim"):
        train.init_decoder_from(_tiny_model(seed=4), wide.save(tmp_path / "wide.safetensors", include_backbone=True))


def test_dice_term_makes_a_small_target_count_as_much_as_a_large_one():
    size = 64
    small, large = torch.zeros(1, 1, size, size), torch.zeros(1, 1, size, size)
    small[..., :4, :4] = 1.0  # 16 pixels
    large[..., :32, :32] = 1.0  # 1024 pixels
    blank = torch.full((1, 1, size, size), -6.0)  # predicts nothing anywhere
    bce_small = train.segmentation_loss(blank, small).item()
    bce_large = train.segmentation_loss(blank, large).item()
    assert bce_small < bce_large / 20  # BCE alone barely notices a missed small object
    dice_small = train.segmentation_loss(blank, small, dice_weight=1.0).item() - bce_small
    dice_large = train.segmentation_loss(blank, large, dice_weight=1.0).item() - bce_large
    assert dice_small > 0.9 and dice_large > 0.9  # missing either is a near-total Dice loss
    perfect = torch.where(small > 0, 12.0, -12.0)
    assert train.segmentation_loss(perfect, small, dice_weight=1.0).item() < 0.05
    with pytest.raises(ValueError, match="dice_weight >= 0"):
        TrainSettings(dice_weight=-1.0)


def test_a_run_saved_before_dice_weight_existed_resumes_with_its_default(data_dir, tmp_path):
    model = _tiny_model()
    cache = build_feature_cache(model, data_dir, "train", tmp_path / "cache", progress=False)
    settings = TrainSettings(steps=4, batch_size=4, warmup=1, save_every=2)
    train_decoder(model, cache, settings, tmp_path / "state.pt", progress=False)
    state = torch.load(tmp_path / "state.pt", weights_only=True)
    del state["settings"]["dice_weight"]
    torch.save(state, tmp_path / "state.pt")
    longer = dataclasses.replace(settings, steps=6)
    assert len(train_decoder(_tiny_model(), cache, longer, tmp_path / "state.pt", resume=True, progress=False)) == 6
    with pytest.raises(ValueError, match="training settings differ"):
        train_decoder(
            _tiny_model(),
            cache,
            dataclasses.replace(longer, steps=8, dice_weight=1.0),
            tmp_path / "state.pt",
            resume=True,
            progress=False,
        )


def test_text_token_decoder_starts_where_the_pooled_one_was_and_reads_each_word(data_dir, tmp_path):
    plain = _tiny_model(seed=3)
    path = plain.save(tmp_path / "plain.safetensors", include_backbone=True)
    model = HiFiCS.from_open_clip(ARCH, None, LAYERS, 16, model_cfg=TINY_CFG, seed=3, text_tokens=True, **DECODER)
    fresh = train.init_decoder_from(model, path)
    assert fresh and all(name.startswith("text_pool.") for name in fresh)
    plain.eval(), model.eval()
    images = model.preprocess([np.zeros((*IMAGE_SHAPE, 3), np.uint8)] * 2)
    texts = ["the smaller red square", "the larger red square"]
    with torch.no_grad():
        # The pool's output map starts at zero: warm-started, the decoder is the one it came from.
        torch.testing.assert_close(model(images, texts), plain(images, texts), rtol=0, atol=0)
        states, valid = model.encode_text_states(texts)
        assert states.shape == (2, TINY_CFG["text_cfg"]["context_length"], 32) and valid.dtype == torch.bool
        assert valid.sum(1).tolist() == [6, 6]  # start, 4 words, end
        torch.nn.init.normal_(model.decoder.text_pool.out.weight)
        pooled = model.decoder.text_pool(states, valid)
        assert not torch.allclose(pooled[0], pooled[1])  # one differing word moves the FiLM condition
        with pytest.raises(ValueError, match="pass encode_text_states"):
            model.decode(model.encode_image(images), model.encode_text(texts), images)

    # A cache built for a pooled-only model gains the token states without recomputing the images.
    cache_dir = tmp_path / "cache"
    plain_cache = build_feature_cache(plain, data_dir, "train", cache_dir, progress=False)
    with pytest.raises(ValueError, match="no text token states"):
        plain_cache.batch(np.array([0]), with_text_states=True)
    images_written = (cache_dir / "images.npy").stat().st_mtime_ns
    cache = build_feature_cache(model, data_dir, "train", cache_dir, progress=False)
    assert (cache_dir / "images.npy").stat().st_mtime_ns == images_written
    assert cache.text_states.shape[:2] == cache.text_valid.shape == (len(cache.texts), 16)
    batch = cache.batch(np.array([0, 1]), with_text_states=True)
    record = dataset.read_split(data_dir, "train")[1]
    torch.testing.assert_close(
        batch.text_states[0][1], model.encode_text_states([record.text])[0][0], atol=1e-2, rtol=0
    )

    keys_before = model.decoder.text_pool.keys.weight.detach().clone()
    losses = train_decoder(model, cache, TrainSettings(steps=20, batch_size=4, lr=3e-3, warmup=3), tmp_path / "s.pt")
    assert np.mean(losses[-5:]) < np.mean(losses[:5])
    assert not torch.equal(model.decoder.text_pool.keys.weight, keys_before)  # the pool learns, not only its output
    loaded = HiFiCS.load(model.save(tmp_path / "tokens.safetensors", include_backbone=True)).eval()
    assert loaded.config.text_tokens
    with torch.no_grad():
        torch.testing.assert_close(loaded(images, texts), model.eval()(images, texts), rtol=0, atol=0)


def test_a_ladders_next_round_reuses_the_image_tower_and_gives_the_uncached_probabilities(monkeypatch):
    grounder = HiFiCSGrounder(_tiny_model(seed=5))
    rng = np.random.default_rng(6)
    rgbs = [rng.integers(0, 255, (*IMAGE_SHAPE, 3), dtype=np.uint8) for _ in range(3)]
    encoded = []
    encode_image = grounder.model.encode_image
    monkeypatch.setattr(grounder.model, "encode_image", lambda images: encoded.append(1) or encode_image(images))
    rounds = [["the red disc"] * 3, ["the red disc"] * 3, ["the red disc on the left"] * 3]
    cached = [grounder.predict_proba_batch(rgbs, queries) for queries in rounds]
    assert len(encoded) == 2  # the repeated call ran the whole model again; the new query did not
    for probabilities, queries in zip(cached, rounds, strict=True):
        with torch.inference_mode():
            logits = grounder.model(grounder.model.preprocess(rgbs), queries)
        for got, expected in zip(probabilities, probabilities_at_image_size(logits, [IMAGE_SHAPE] * 3), strict=True):
            assert np.array_equal(got, expected)
    before = len(encoded)
    other = [rgbs[0], rgbs[2], rgbs[1]]  # other images (the same ones in another order) are encoded
    grounder.predict_proba_batch(other, ["the blue square"] * 3)
    assert len(encoded) == before + 1
