"""``grounded-sam`` and ``owlv2-sam`` on tiny random-weight models written by ``save_pretrained``: masks, one
forward pass per batch, the box -> pixel mappings (OWLv2's square padding), SAM's mask resizing, the
missing-weights message, and one episode (tests/test_all_grounders.py runs them through hifics-bench).
Offline: every model and tokenizer is built here (tests/zoo_models.py)."""

from __future__ import annotations

import importlib
from types import SimpleNamespace
from unittest import mock

import huggingface_hub.constants
import numpy as np
import pytest
import torch
from episodes import run_episode

from grounding import load_grounder
from grounding.base import check_mask
from grounding.zoo.grounded_sam import GroundedSAM, caption
from grounding.zoo.hf import WeightsUnavailableError, box_mask
from grounding.zoo.owlv2_sam import OWLv2SAM
from grounding.zoo.sam import SamBoxSegmenter

# The zoo modules import transformers only when a grounder is built, so the imports above need none.
transformers = pytest.importorskip("transformers", reason="the zoo grounders need transformers (the zoo extra)")
try:
    importlib.import_module("torchvision")
except ModuleNotFoundError:
    pass  # transformers then uses its PIL image processors
except RuntimeError as error:  # e.g. "operator torchvision::nms does not exist": built for another torch
    pytest.skip(f"torchvision is installed but broken: {error}", allow_module_level=True)
from zoo_models import WORDS  # noqa: E402  (it imports transformers)

QUERIES = ("the red apple", "a small blue mug", "the green cube left of the bottle")
H, W = 480, 640
TARGET = (128.0, 192.0, 192.0, 288.0)  # (x0, y0, x1, y1) pixels of the stub detectors' box


@pytest.fixture(scope="module")
def grounded_sam(dino_dir, sam_dir):
    # a threshold just above 0 so that random weights still yield boxes and SAM runs
    return GroundedSAM(detector=dino_dir, segmenter=sam_dir, box_threshold=1e-6, text_threshold=1e-6, device="cpu")


@pytest.fixture(scope="module")
def owlv2_sam(owl_dir, sam_dir):
    return OWLv2SAM(detector=owl_dir, segmenter=sam_dir, box_threshold=1e-6, device="cpu")


@pytest.fixture(params=["grounded-sam", "owlv2-sam"])
def grounder(request):
    return request.getfixturevalue(request.param.replace("-", "_"))


def _images(n: int) -> list[np.ndarray]:
    """Grey images with a few coloured rectangles, different in each."""
    rng = np.random.default_rng(7)
    images = [np.full((H, W, 3), 90, np.uint8) for _ in range(n)]
    for rgb in images:
        for x, y in rng.integers(0, [W - 100, H - 100], (3, 2)):
            rgb[y : y + 80, x : x + 100] = rng.integers(0, 256, 3)
    return images


def test_predict_returns_a_binary_mask_at_image_resolution(grounder):
    mask = grounder.predict(_images(1)[0], QUERIES[0])
    assert mask.dtype == np.bool_ and mask.shape == (H, W)
    check_mask(mask, (H, W))
    assert len(grounder.last_boxes) == 1 and grounder.last_boxes[0].best is not None
    long_query = " ".join(WORDS * 3)  # 36 words: more tokens than either text tower has positions
    assert grounder.predict(_images(1)[0], long_query).shape == (H, W)


def test_predict_batch_is_one_forward_pass_and_equals_single_predicts(grounder):
    images = _images(3)
    singles = [grounder.predict(rgb, query) for rgb, query in zip(images, QUERIES, strict=True)]
    calls = []
    hooks = [
        grounder.model.register_forward_hook(lambda *_: calls.append("detector")),
        grounder.segmenter.model.register_forward_hook(lambda *_: calls.append("segmenter")),
    ]
    try:
        batch = grounder.predict_batch(images, list(QUERIES))
    finally:
        for hook in hooks:
            hook.remove()
    assert calls == ["detector", "segmenter"]
    np.testing.assert_array_equal(np.stack(batch), np.stack(singles))
    assert all(mask.any() for mask in batch)  # a real comparison, not of empty masks


def _sam_spy(grounder):
    """Records the calls to SAM (``spy.call_args.args[1]``: the boxes handed to it) and runs them."""
    return mock.patch.object(grounder.segmenter, "segment", wraps=grounder.segmenter.segment)


def test_grounding_dino_boxes_land_on_the_right_pixels(grounded_sam, monkeypatch):
    def stub(**inputs):
        batch = len(inputs["pixel_values"])
        logits = torch.full((batch, 10, 32), -torch.inf)
        boxes = torch.full((batch, 10, 4), 0.5)
        logits[:, 0, 1], boxes[:, 0] = 0.0, torch.tensor([0.7, 0.7, 0.2, 0.2])  # score 0.5: a runner-up
        logits[:, 1, 1], boxes[:, 1] = 5.0, torch.tensor([0.25, 0.5, 0.1, 0.2])  # normalised (cx, cy, w, h)
        return SimpleNamespace(logits=logits, pred_boxes=boxes)

    monkeypatch.setattr(grounded_sam.model, "forward", stub)
    with _sam_spy(grounded_sam) as spy:
        grounded_sam.predict_batch(_images(2), list(QUERIES[:2]))
    np.testing.assert_allclose(spy.call_args.args[1], [TARGET, TARGET], atol=1e-3)  # one SAM call, both boxes
    detections = grounded_sam.last_boxes[0]
    np.testing.assert_allclose(detections.scores, [torch.sigmoid(torch.tensor(5.0)).item(), 0.5], atol=1e-6)
    np.testing.assert_allclose(detections.boxes[1], [384, 288, 512, 384], atol=1e-3)


def test_owlv2_boxes_are_fractions_of_the_padded_square(owlv2_sam, monkeypatch):
    # 640x480 is padded at the bottom to 640x640: y fractions are of 640, not of 480
    padded = {
        5.0: [0.25, 0.375, 0.1, 0.15],  # TARGET: x 128..192, y 192..288
        2.0: [0.5, 0.75, 0.1, 0.1],  # y 448..512: clipped to the image's bottom, 480
        9.0: [0.5, 0.9, 0.1, 0.1],  # y 544..608: wholly in the padding, dropped although it scores best
    }

    def stub(**inputs):
        batch = len(inputs["pixel_values"])
        logits = torch.full((batch, 16, 1), -50.0)
        boxes = torch.full((batch, 16, 4), 0.5)
        for patch, (logit, box) in enumerate(padded.items()):
            logits[:, patch, 0], boxes[:, patch] = logit, torch.tensor(box)
        return SimpleNamespace(logits=logits, pred_boxes=boxes)

    monkeypatch.setattr(owlv2_sam.model, "forward", stub)
    with _sam_spy(owlv2_sam) as spy:
        assert owlv2_sam.predict(_images(1)[0], QUERIES[0]).shape == (H, W)
    np.testing.assert_allclose(spy.call_args.args[1][0], TARGET, atol=1e-3)
    np.testing.assert_allclose(owlv2_sam.last_boxes[0].boxes, [TARGET, [288, 448, 352, 480]], atol=1e-3)


def test_sam_masks_come_back_at_each_images_resolution_and_place(sam_dir, monkeypatch):
    segmenter = SamBoxSegmenter(sam_dir, device="cpu")

    def stub(pixel_values, **_):
        # SAM's low-res logits cover the padded 32x32 input at half resolution: this 16x16 grid
        low_res = torch.full((len(pixel_values), 1, 1, 16, 16), -10.0)
        low_res[..., 4:8, 2:6] = 10.0  # rows 8..16, columns 4..12 of the padded input
        return SimpleNamespace(pred_masks=low_res)

    monkeypatch.setattr(segmenter.model, "forward", stub)
    small = np.zeros((120, 160, 3), np.uint8)
    masks = segmenter.segment([_images(1)[0], small, small], [np.array(TARGET), None, np.array([0, 0, 9, 9])])
    assert [(m.shape, m.dtype) for m in masks] == [((H, W), bool), ((120, 160), bool), ((120, 160), bool)]
    # 640x480 was resized by 1/20 to 32x24 and padded below: padded pixel p is original pixel 20 p
    _assert_is_the_block(masks[0], (80, 160, 240, 320))
    assert not masks[1].any()  # no box, no mask
    _assert_is_the_block(masks[2], (20, 40, 60, 80))


def _assert_is_the_block(mask: np.ndarray, box: tuple[int, int, int, int]) -> None:
    """``mask`` is the pixel box ``box``, up to the corners that bilinear upsampling rounds off."""
    ys, xs = np.nonzero(mask)
    assert (xs.min(), ys.min(), xs.max() + 1, ys.max() + 1) == box
    block = box_mask(box, *mask.shape)
    assert not (mask & ~block).any() and np.count_nonzero(mask) > 0.95 * np.count_nonzero(block)


def test_sam_segment_says_what_is_wrong_with_a_box(sam_dir):
    segmenter = SamBoxSegmenter(sam_dir, device="cpu")
    with pytest.raises(ValueError, match="one box"):
        segmenter.segment(_images(2), [None])
    with pytest.raises(ValueError, match=r"boxes\[0\] must be four finite"):
        segmenter.segment(_images(1), [np.array([0.0, np.nan, 5.0, 5.0])])


def test_grounding_dino_caption_is_lower_case_and_ends_with_a_full_stop():
    assert caption("  The Red Apple ") == "the red apple."
    assert caption("a mug.") == "a mug."


@pytest.mark.parametrize("cls", [GroundedSAM, OWLv2SAM])
@pytest.mark.parametrize("threshold", [0, -0.1, 1.5, True, "0.3"])
def test_thresholds_outside_zero_one_are_refused_before_loading(cls, threshold):
    with pytest.raises(ValueError, match=r"box_threshold must be a number in \(0, 1\]"):
        cls(detector="hifics-sim-tests/never-loaded", box_threshold=threshold)


@pytest.mark.parametrize("cls, name", [(GroundedSAM, "grounded-sam"), (OWLv2SAM, "owlv2-sam")])
@pytest.mark.parametrize("slot", ["detector", "segmenter"])
def test_missing_checkpoint_is_one_line_naming_grounder_checkpoint_and_download(
    cls, name, slot, dino_dir, owl_dir, sam_dir, monkeypatch
):
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    monkeypatch.setattr(huggingface_hub.constants, "HF_HUB_OFFLINE", True)  # read once, at import
    missing = f"hifics-sim-tests/no-such-{slot}"
    folders = {"detector": dino_dir if cls is GroundedSAM else owl_dir, "segmenter": sam_dir} | {slot: missing}
    with pytest.raises(WeightsUnavailableError) as caught:
        cls(**folders, device="cpu")
    message = str(caught.value)
    assert "\n" not in message and "Traceback" not in message and "couldn't connect" not in message
    assert f"'{name}'" in message and f"{slot} '{missing}'" in message and f"hf download {missing}" in message


def test_an_episode_runs_to_the_end_with_grounded_sam(dino_dir, sam_dir):
    spec = "grounding.zoo.grounded_sam:GroundedSAM"  # the path a plug-in name takes through the registry
    info, steps = run_episode(load_grounder(spec, detector=dino_dir, segmenter=sam_dir, device="cpu"))
    assert steps >= 2 and info["sa"] is not None and info["ga"] in (0.0, 100.0)
