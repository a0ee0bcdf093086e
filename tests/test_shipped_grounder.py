"""The committed `hifics-sim` grounder on held-out env scenes: what its tuned text tower is for."""

import pytest

from grounding import load_grounder
from grounding.metrics import mask_iou
from hifics_sim.env import HiFiCSGraspEnv

OPPOSITE = {"smaller": "larger", "larger": "smaller"}


@pytest.mark.parametrize("seed", [3_503_003, 3_503_011, 3_503_053])
def test_smaller_and_larger_mark_different_look_alikes(seed):
    # Held-out level-3 episodes of benchmarks/grounder_sa.py whose minimal query needs a size word
    # (a larger red apple, a smaller apple, a smaller plug, on the 101-object textured catalog).
    # With the first CLIP's text tower both words embedded alike and marked the same object.
    # Measured on seeds 3503000-3503059: apples and plugs are told apart, the mini cans are not.
    env = HiFiCSGraspEnv(level=3)
    try:
        obs, info = env.reset(seed=seed)
    finally:
        env.close()
    word = next(w for w in OPPOSITE if w in obs["query"].split())
    noun = info["target_name"]
    grounder = load_grounder("hifics-sim", num_threads=1)
    right = grounder.predict(obs["rgb"], f"Pick the {word} {noun}.")
    wrong = grounder.predict(obs["rgb"], f"Pick the {OPPOSITE[word]} {noun}.")
    target = info["target_mask"]
    assert mask_iou(right, target) > 0.85
    assert wrong.any() and not (wrong & target).any()
