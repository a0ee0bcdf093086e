from __future__ import annotations

import numpy as np
import pytest

from grounding.dataset import GroundingRecord
from grounding.training.relation_pairs import relation_twins
from grounding.training.train import TrainSettings, train_decoder


def _record(image: str, mask: str, text: str, **attributes: str) -> GroundingRecord:
    return GroundingRecord(f"{image}.png", f"{image}_{mask}.png", text, attributes=attributes, count=len(attributes))


def test_a_twin_is_the_swapped_query_on_the_one_other_object_it_describes():
    records = [
        _record("a", "big", "Pick the larger red apple.", name="apple", color="red", size="larger"),
        _record("a", "big", "Pick the apple on the left.", name="apple", position="left"),
        _record("a", "small", "Grab the smaller apple.", name="apple", size="smaller"),
        _record("a", "small", "Grab the red apple on the right.", name="apple", color="red", position="right"),
        _record("a", "can", "Grab the can.", name="coke can"),
        # Another image: two objects would fit the swapped query, so there is no twin.
        _record("b", "one", "Pick the smaller pear.", name="pear", size="smaller"),
        _record("b", "two", "Pick the larger pear.", name="pear", size="larger"),
        _record("b", "three", "Pick the larger pear!", name="pear", size="larger"),
        # The word twice in the text: the swap would be ambiguous.
        _record("c", "one", "the smaller one, the smaller pear", name="pear", size="smaller"),
        _record("c", "two", "the larger pear", name="pear", size="larger"),
    ]
    twins = relation_twins(records)
    # The first apple's known attributes (red, larger, left) hold for "the smaller red apple"'s twin object.
    assert twins.record[0] == 2 and twins.text[0] == "Pick the smaller red apple."
    assert twins.record[1] == 2 and twins.text[1] == "Pick the apple on the right."
    assert twins.record[2] == 0 and twins.text[2] == "Grab the larger apple."
    # Size is tried first; the small apple has no size in this query, so its position is swapped.
    assert twins.record[3] == 0 and twins.text[3] == "Grab the red apple on the left."
    assert twins.record[4] == -1 and twins.text[4] is None
    assert twins.record[5] == -1  # "the larger pear" fits two pears
    assert twins.record[6] == 5 and twins.record[7] == 5
    assert twins.record[8] == -1 and twins.record[9] == 8
    assert twins.twinned.tolist() == [0, 1, 2, 3, 6, 7, 9]


def test_relation_pairs_are_checked():
    with pytest.raises(ValueError, match="relation_pairs must be in"):
        TrainSettings(batch_size=4, relation_pairs=3)


class _RecordingCache:
    """A cache that records the indices of every batch it assembles."""

    def __init__(self, cache):
        self.cache, self.batches = cache, []

    def __len__(self):
        return len(self.cache)

    def __getattr__(self, name):
        return getattr(self.cache, name)

    def batch(self, indices, *args, **kwargs):
        self.batches.append(np.asarray(indices).copy())
        return self.cache.batch(indices, *args, **kwargs)


def test_every_batch_holds_the_pairs_and_their_twins(tmp_path):
    from test_hifics import _tiny_model  # the tiny model and the toy export of the HiFi-CS tests

    from grounding import dataset
    from grounding.training.features import build_feature_cache

    rng = np.random.default_rng(0)
    records = []
    for scene in range(3):
        rgb = rng.integers(0, 255, (48, 64, 3), dtype=np.uint8)
        dataset.save_rgb(tmp_path / f"s{scene}.png", rgb)
        for side in ("left", "right"):
            mask = np.zeros((48, 64), bool)
            mask[10:30, (5 if side == "left" else 40) : (25 if side == "left" else 60)] = True
            dataset.save_mask(tmp_path / f"s{scene}_{side}.png", mask)
            records.append(
                GroundingRecord(
                    f"s{scene}.png",
                    f"s{scene}_{side}.png",
                    f"the disc on the {side}",
                    attributes={"position": side},
                    count=1,
                )
            )
    dataset.write_split(records, tmp_path, "train")
    model = _tiny_model()
    cache = _RecordingCache(build_feature_cache(model, tmp_path, "train", tmp_path / "cache", progress=False))
    twins = relation_twins(dataset.read_split(tmp_path, "train"))
    assert len(twins.twinned) == 6
    settings = TrainSettings(steps=3, batch_size=4, lr=1e-3, warmup=1, relation_pairs=2)
    train_decoder(model, cache, settings, tmp_path / "state.pt", progress=False, twins=twins)
    for indices in cache.batches:
        assert indices[2:4].tolist() == twins.record[indices[:2]].tolist()
    with pytest.raises(ValueError, match="needs the relation twins"):
        train_decoder(_tiny_model(), cache, settings, tmp_path / "other.pt", progress=False)
