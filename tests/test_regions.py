"""From a probability map to one object's mask: ``grounding.regions`` and the grounders that use it."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

from grounding.regions import most_probable_region


def _two_blobs() -> np.ndarray:
    probabilities = np.zeros((40, 60), np.float32)
    probabilities[5:25, 5:25] = 0.6  # a broad, moderately sure region: mass 240
    probabilities[30:34, 40:44] = 0.99  # a small, very sure blob: mass 15.8
    return probabilities


def test_keeps_the_region_with_the_most_mass_not_the_highest_peak():
    probabilities = _two_blobs()
    region = most_probable_region(probabilities, 0.5)
    assert region.dtype == bool and region.shape == probabilities.shape
    assert np.array_equal(region, probabilities == np.float32(0.6))
    # Raised above the broad region's level, only the small blob is left.
    assert np.array_equal(most_probable_region(probabilities, 0.7), probabilities > 0.7)


def test_region_is_one_connected_part_of_the_thresholded_map():
    probabilities = np.random.default_rng(0).random((48, 64)).astype(np.float32)
    region = most_probable_region(probabilities, 0.5)
    assert ndimage.label(region)[1] == 1
    assert not (region & (probabilities <= 0.5)).any()
    assert most_probable_region(probabilities, 0.5).tolist() == region.tolist()  # deterministic


def test_nothing_above_the_threshold_gives_an_empty_mask():
    region = most_probable_region(np.full((8, 8), 0.2, np.float32), 0.4)
    assert region.shape == (8, 8) and not region.any()


@pytest.mark.parametrize(
    ("probabilities", "threshold", "message"),
    [
        (np.zeros((2, 3, 4), np.float32), 0.5, r"\(H, W\) float array, got shape \(2, 3, 4\)"),
        (np.zeros((4, 4), np.uint8), 0.5, "dtype uint8"),
        (np.zeros((4, 4), np.float32), 1.0, r"threshold must be in \[0, 1\), got 1.0"),
        (np.zeros((4, 4), np.float32), -0.1, "threshold"),
    ],
)
def test_bad_input_is_named(probabilities, threshold, message):
    with pytest.raises(ValueError, match=message):
        most_probable_region(probabilities, threshold)


def test_shipped_grounder_drops_the_look_alikes_on_a_held_out_scene():
    from grounding import load_grounder
    from grounding.metrics import mask_iou
    from hifics_sim.env import HiFiCSGraspEnv

    env = HiFiCSGraspEnv(level=3)
    try:
        # A held-out level-3 scene of benchmarks/diagnostics/grounder_sa.py: "the blue food container"; the plain
        # mask also covers part of another blue object (IoU 0.71; the one region 0.99).
        obs, info = env.reset(seed=3_503_017)
    finally:
        env.close()
    grounder = load_grounder("hifics-sim", num_threads=1)
    probabilities = grounder.predict_proba_batch([obs["rgb"]], [obs["query"]])[0]
    plain = probabilities > grounder.threshold
    mask = grounder.predict(obs["rgb"], obs["query"])
    assert ndimage.label(plain)[1] > 1 and ndimage.label(mask)[1] == 1
    assert not (mask & ~plain).any()
    target = info["target_mask"]
    assert mask_iou(mask, target) > max(0.9, mask_iou(plain, target))
    assert np.array_equal(mask, grounder.predict(obs["rgb"], obs["query"]))
