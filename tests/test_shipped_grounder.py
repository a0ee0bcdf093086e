"""The committed `hifics-sim` grounder on held-out env scenes: what its tuned text tower is for."""

import pytest

from grounding import load_grounder
from grounding.metrics import mask_iou
from hifics_sim.env import HiFiCSGraspEnv

OPPOSITE = {"smaller": "larger", "larger": "smaller"}


@pytest.mark.parametrize("seed", [3_503_019, 3_503_044, 3_503_045])
def test_smaller_and_larger_mark_different_look_alikes(seed):
    # Held-out level-3 episodes of benchmarks/diagnostics/grounder_sa.py whose minimal query needs a size word
    # (a smaller apple, a smaller apple, a larger white plug, on the 101-object textured catalog).
    # With the first CLIP's text tower both words embedded alike and marked the same object.
    # Measured on seeds 3503000-3503059, the 32 whose minimal query has a size word: the shipped model
    # passes this check on 10 (3503001, 003, 011, 016, 019, 028, 044, 045, 050, 058). These three also pass
    # with most of the weaker text towers compared in grounding/checkpoints/README.md, so a failure here is
    # a regression rather than a borderline case (benchmarks/diagnostics/size_words.py measures them all).
    env = HiFiCSGraspEnv(level=3)
    try:
        obs, info = env.reset(seed=seed)
    finally:
        env.close()
    # The size value, not the word: the query may say it with a synonym ("bigger", "small").
    word = info["ladder"][0]["attributes"]["size"]
    noun = info["target_name"]
    grounder = load_grounder("hifics-sim", num_threads=1)
    right = grounder.predict(obs["rgb"], f"Pick the {word} {noun}.")
    wrong = grounder.predict(obs["rgb"], f"Pick the {OPPOSITE[word]} {noun}.")
    target = info["target_mask"]
    assert mask_iou(right, target) > 0.85
    assert wrong.any() and not (wrong & target).any()
