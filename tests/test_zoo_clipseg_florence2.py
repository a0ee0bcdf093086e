"""``clipseg`` and ``florence2`` on tiny random-weight models written by ``save_pretrained``: masks, one forward
pass / one ``generate`` per batch, CLIPSeg's logits -> pixels mapping, Florence-2's polygon rasteriser and its
text -> mask path through the real processor, the missing-weights message, and one episode
(tests/test_all_grounders.py runs them through hifics-bench). Offline: every model, tokenizer and processor
is built here (tests/zoo_models.py)."""

from __future__ import annotations

import importlib
import json

import numpy as np
import pytest

transformers = pytest.importorskip(
    "transformers", reason="the zoo grounders need transformers: pip install -e '.[zoo]'"
)
try:
    importlib.import_module("torchvision")
except ModuleNotFoundError:
    pass  # transformers then uses its PIL image processors
except RuntimeError as error:  # e.g. "operator torchvision::nms does not exist": built for another torch
    pytest.skip(f"torchvision is installed but broken: {error}", allow_module_level=True)
import torch  # noqa: E402
from episodes import run_episode  # noqa: E402

from grounding import load_grounder  # noqa: E402
from grounding.base import check_mask  # noqa: E402
from grounding.zoo.clipseg import CLIPSeg  # noqa: E402
from grounding.zoo.florence2 import Florence2, polygons_to_mask  # noqa: E402
from grounding.zoo.hf import WeightsUnavailableError  # noqa: E402

QUERIES = ("the red apple", "a small blue mug", "the green cube left of the bottle")
H, W = 480, 640
# Florence-2's location bins for the rectangle (128, 192)-(192, 288) at 640 x 480: int((bin + 0.5) * size / 1000).
RECTANGLE_TEXT = "</s><s><loc_200><loc_400><loc_300><loc_400><loc_300><loc_600><loc_200><loc_600></s><pad>"


def _images(n: int = 3) -> list[np.ndarray]:
    rng = np.random.default_rng(0)
    return [rng.integers(0, 256, (H, W, 3), dtype=np.uint8) for _ in range(n)]


def _parameters(model) -> int:
    return sum(p.numel() for p in model.parameters())


@pytest.fixture(scope="module")
def clipseg(clipseg_dir):
    return CLIPSeg(checkpoint=clipseg_dir, device="cpu")


@pytest.fixture(scope="module")
def florence2(florence2_dir):
    return Florence2(checkpoint=florence2_dir, device="cpu", max_new_tokens=12, num_beams=2)


@pytest.fixture(params=["clipseg", "florence2"])
def grounder(request):
    return request.getfixturevalue(request.param)


def test_the_tiny_models_are_tiny(clipseg, florence2):
    assert _parameters(clipseg.model) < 100_000 and _parameters(florence2.model) < 200_000


def test_predict_returns_a_binary_mask_at_image_resolution(grounder):
    mask = grounder.predict(_images(1)[0], QUERIES[0])
    assert check_mask(mask, (H, W)).dtype == bool and mask.dtype == bool


def test_predict_batch_is_one_pass_and_equals_single_predicts(grounder, monkeypatch):
    calls = []
    name = "forward" if isinstance(grounder, CLIPSeg) else "generate"  # Florence-2's generate runs many forwards
    original = getattr(grounder.model, name)
    monkeypatch.setattr(grounder.model, name, lambda *args, **kwargs: calls.append(1) or original(*args, **kwargs))
    images = _images()
    batch = grounder.predict_batch(images, list(QUERIES))
    assert len(batch) == 3 and len(calls) == 1
    singles = [grounder.predict(image, query) for image, query in zip(images, QUERIES, strict=True)]
    for together, alone in zip(batch, singles, strict=True):
        assert together.shape == (H, W) and np.array_equal(together, alone)
    assert grounder.predict_batch([], []) == []


def _stub_clipseg_logits(clipseg, monkeypatch, probabilities: np.ndarray) -> None:
    """The model returns the logits of ``probabilities`` (S, S), for every image of the batch."""
    logits = torch.logit(torch.as_tensor(probabilities, dtype=torch.float32))
    forward = lambda **inputs: transformers.modeling_outputs.ModelOutput(  # noqa: E731
        logits=logits.expand(len(inputs["pixel_values"]), *logits.shape)
    )
    monkeypatch.setattr(clipseg.model, "forward", forward)


def test_clipseg_low_res_probabilities_map_onto_the_image_pixels(clipseg, monkeypatch):
    # The left 8 of 32 columns sit as far above the threshold as the rest sit below: bilinear interpolation of
    # the probabilities (align_corners=False, 20 pixels a column) crosses the threshold exactly at x = 160.
    # Interpolating the logits instead would cross it left of there.
    t = clipseg.threshold
    probabilities = np.full((32, 32), t - 0.25)
    probabilities[:, :8] = t + 0.25
    _stub_clipseg_logits(clipseg, monkeypatch, probabilities)
    mask = clipseg.predict(_images(1)[0], QUERIES[0])
    assert mask.shape == (H, W) and mask[:, :160].all() and not mask[:, 160:].any()


def test_clipseg_single_region_keeps_the_most_probable_blob(clipseg, monkeypatch):
    probabilities = np.full((32, 32), 0.01)
    probabilities[4:12, 4:12] = 0.99  # a strong blob top left, about 160 x 120 pixels
    probabilities[20:28, 20:24] = 0.6  # a weaker, smaller one bottom right
    _stub_clipseg_logits(clipseg, monkeypatch, probabilities)
    image = _images(1)[0]
    both = clipseg.predict(image, QUERIES[0])
    monkeypatch.setattr(clipseg, "single_region", True)
    one = clipseg.predict(image, QUERIES[0])
    assert both[:, W // 2 :].any() and not one[:, W // 2 :].any()
    assert one[80:160, 100:220].all() and np.array_equal(one, both & (np.arange(W) < W // 2)[None, :])


def test_rectangle_polygon_sets_exactly_its_pixels():
    mask = polygons_to_mask([[128, 192, 192, 192, 192, 288, 128, 288]], H, W)
    assert mask.shape == (H, W) and mask.sum() == 64 * 96 and mask[192:288, 128:192].all()
    assert mask[192, 128] and mask[287, 191] and not mask[191, 128] and not mask[192, 127]
    assert not mask[288, 191] and not mask[287, 192]


def test_polygons_unite_clip_to_the_image_and_degenerate_ones_cover_nothing():
    triangle = np.array([[0.0, 0.0], [10.0, 0.0], [0.0, 10.0]])  # pixel centres with u + v + 1 < 10
    mask = polygons_to_mask([triangle, [-50, 470, 700, 470, 700, 500, -50, 500], [5, 5, 9, 9]], H, W)
    u, v = np.meshgrid(np.arange(W), np.arange(H))
    assert np.array_equal(mask, (u + v + 1 < 10) | (v >= 470))
    assert not polygons_to_mask([], H, W).any()
    with pytest.raises(ValueError, match=r"polygons\[0\] must hold finite x, y pairs, got 5 values"):
        polygons_to_mask([[1, 2, 3, 4, 5]], H, W)


def test_florence2_asks_for_segmentation_and_its_generated_text_becomes_the_mask(florence2, monkeypatch):
    prompts = []
    ids = florence2.processor.tokenizer(RECTANGLE_TEXT, add_special_tokens=False, return_tensors="pt").input_ids

    def generate(**inputs):
        prompts.extend(florence2.processor.batch_decode(inputs["input_ids"], skip_special_tokens=True))
        return ids.expand(len(inputs["input_ids"]), -1)

    monkeypatch.setattr(florence2.model, "generate", generate)
    masks = florence2.predict_batch(_images(2), list(QUERIES[:2]))
    # The processor words the task token as Florence-2 was trained: "Locate ... in the image with mask".
    assert prompts == [f"Locate {q} in the image with mask" for q in QUERIES[:2]]
    assert [m.sum() for m in masks] == [64 * 96] * 2 and masks[1][192:288, 128:192].all()
    assert not florence2.mask_from_text("</s><s></s>", H, W).any()  # no polygon, empty mask


@pytest.mark.parametrize(
    ("cls", "name", "checkpoint"),
    [(CLIPSeg, "clipseg", "hifics-sim-tests/no-clipseg"), (Florence2, "florence2", "hifics-sim-tests/no-florence")],
)
def test_missing_checkpoint_is_one_line_naming_grounder_checkpoint_and_download(cls, name, checkpoint, monkeypatch):
    import huggingface_hub

    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    monkeypatch.setattr(huggingface_hub.constants, "HF_HUB_OFFLINE", True)  # read once, at import
    with pytest.raises(WeightsUnavailableError) as error:
        cls(checkpoint=checkpoint, device="cpu")
    message = str(error.value)
    assert "\n" not in message and f"'{name}'" in message and checkpoint in message
    assert f"hf download {checkpoint}" in message


@pytest.mark.parametrize("threshold", [0, 1, 1.5, -0.1, "0.3", True])
def test_clipseg_threshold_outside_zero_one_is_refused_before_loading(threshold):
    with pytest.raises(ValueError, match="threshold must be a number in"):
        CLIPSeg(checkpoint="never-loaded", threshold=threshold)


@pytest.mark.parametrize("kwargs", [{"max_new_tokens": 0}, {"num_beams": 1.5}])
def test_florence2_generation_settings_are_checked_before_loading(kwargs):
    with pytest.raises(ValueError, match="must be an integer >= 1"):
        Florence2(checkpoint="never-loaded", **kwargs)


def test_florence2_says_a_remote_code_checkpoint_is_the_wrong_format(tmp_path):
    legacy = {"model_type": "florence2", "text_config": {"model_type": "florence2_language"}, "vision_config": {}}
    (tmp_path / "config.json").write_text(json.dumps(legacy))
    with pytest.raises(ValueError, match="remote-code Florence-2 format.*florence-community/Florence-2-base"):
        Florence2(checkpoint=str(tmp_path), device="cpu")


def test_an_episode_runs_to_the_end_with_clipseg(clipseg_dir):
    grounder = load_grounder("grounding.zoo.clipseg:CLIPSeg", checkpoint=clipseg_dir, device="cpu")
    info, steps = run_episode(grounder)
    assert steps >= 2 and info["sa"] is not None and info["ga"] in (0.0, 100.0)
