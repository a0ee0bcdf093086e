"""The committed `hifics-sim` grounder on held-out env scenes: what its tuned text tower is for."""

import pytest

from grounding import load_grounder
from grounding.metrics import mask_iou
from hifics_sim.env import HiFiCSGraspEnv


@pytest.mark.parametrize(("seed", "noun"), [(3_503_003, "apple"), (3_503_035, "food container")])
def test_smaller_and_larger_mark_different_look_alikes(seed, noun):
    # Held-out level-3 episodes of benchmarks/grounder_sa.py whose minimal query is "the smaller <noun>".
    # With the first CLIP's text tower both queries embedded alike and marked the same object.
    env = HiFiCSGraspEnv(level=3)
    try:
        obs, info = env.reset(seed=seed)
    finally:
        env.close()
    assert "smaller" in obs["query"]
    grounder = load_grounder("hifics-sim", num_threads=1)
    smaller = grounder.predict(obs["rgb"], f"Pick the smaller {noun}.")
    larger = grounder.predict(obs["rgb"], f"Pick the larger {noun}.")
    target = info["target_mask"]
    assert mask_iou(smaller, target) > 0.85
    assert larger.sum() > smaller.sum() and not (larger & target).any()
