"""Recoloured copies of an exported split (grounding.training.recolour)."""

import json

import numpy as np
import pytest

from grounding.dataset import GroundingRecord, load_mask, load_rgb, read_split, save_mask, save_rgb, write_split
from grounding.training.recolour import recolour_object, recolour_split, to_lab

COLOURS = {"red": (200, 30, 30), "yellow": (230, 210, 40), "blue": (30, 60, 200)}


def _square(y, x, size=20, shape=(64, 96)):
    mask = np.zeros(shape, bool)
    mask[y : y + size, x : x + size] = True
    return mask


def test_recolour_object_moves_the_masks_mean_and_nothing_else():
    rng = np.random.default_rng(0)
    # a red object's shading and print: a base colour with a spread of about 15 levels
    rgb = np.clip(np.array([160, 40, 40]) + rng.normal(0, 15, (64, 96, 3)), 0, 255).astype(np.uint8)
    mask = _square(10, 10)
    target = np.array([60.0, -5.0, 55.0], np.float32)
    out = recolour_object(rgb, mask, target)
    assert out.dtype == np.uint8 and out.shape == rgb.shape
    assert np.array_equal(out[~mask], rgb[~mask])
    assert np.abs(to_lab(out)[mask].mean(axis=0) - target).max() < 2.0  # the mean lands on the target
    # the texture is kept: the pixels' spread about their mean is not flattened
    assert to_lab(out)[mask][:, 0].std() > 0.5 * to_lab(rgb)[mask][:, 0].std()


def test_recolour_object_rejects_bad_input():
    rgb = np.zeros((64, 96, 3), np.uint8)
    with pytest.raises(ValueError, match="mask is empty"):
        recolour_object(rgb, np.zeros((64, 96), bool), np.zeros(3))
    with pytest.raises(ValueError, match="mask must be"):
        recolour_object(rgb, np.ones((32, 32), bool), np.zeros(3))
    with pytest.raises(ValueError, match="uint8"):
        recolour_object(rgb.astype(np.float32), _square(0, 0), np.zeros(3))


def _tiny_export(root):
    """One image: a red apple, a red apple, a yellow banana and a blue pepsi can (squares of their colours)."""
    (root / "s").mkdir(parents=True)
    rgb = np.full((64, 96, 3), 120, np.uint8)
    objects = [("apple", "red", (5, 5)), ("apple", "red", (5, 40)), ("banana", "yellow", (35, 5)),
               ("pepsi can", "blue", (35, 40))]  # fmt: skip
    records = []
    for k, (name, colour, (y, x)) in enumerate(objects):
        mask = _square(y, x)
        rgb[mask] = COLOURS[colour]
        save_mask(root / "s" / f"mask_{k}.png", mask)
        texts = [(f"the {name}", {"name": name}), (f"the {colour} {name}", {"name": name, "color": colour})]
        for text, attributes in texts:
            records.append(GroundingRecord("s/rgb.png", f"s/mask_{k}.png", text, None, attributes, len(attributes),
                                           name=name))  # fmt: skip
    save_rgb(root / "s" / "rgb.png", rgb)
    write_split(records, root, "train")
    return records


def test_recolour_split_rewrites_the_targets_queries_only_where_they_still_hold(tmp_path):
    originals = _tiny_export(tmp_path)
    images, added = recolour_split(tmp_path, "train", "train_recoloured", seed=3)
    records = read_split(tmp_path, "train_recoloured")
    assert records[: len(originals)] == originals and len(records) == len(originals) + added
    copies = records[len(originals) :]
    assert images == 4  # one image per object
    by_mask = {}
    for record in copies:
        by_mask.setdefault(record.mask_path, []).append(record)
    # the two apples share a name: their colour query could name either after a recolour, so it is dropped
    for k in (0, 1):
        assert [r.text for r in by_mask[f"s/mask_{k}.png"]] == ["the apple"]
    for k, (name, old) in {2: ("banana", "yellow"), 3: ("pepsi can", "blue")}.items():
        plain, coloured = by_mask[f"s/mask_{k}.png"]
        assert plain.text == f"the {name}"
        new = coloured.attributes["color"]
        assert new != old and new in COLOURS and coloured.text == f"the {new} {name}"
        assert plain.rgb_path == coloured.rgb_path and plain.rgb_path.startswith("recoloured/train_recoloured/")
    # the recoloured image differs from the original on the target's pixels only
    for mask_path, group in by_mask.items():
        before, after = load_rgb(tmp_path / "s/rgb.png"), load_rgb(tmp_path / group[0].rgb_path)
        mask = load_mask(tmp_path / mask_path).astype(bool)
        assert np.array_equal(before[~mask], after[~mask]) and not np.array_equal(before[mask], after[mask])


def test_recolour_split_is_deterministic_and_resumes(tmp_path):
    _tiny_export(tmp_path)
    recolour_split(tmp_path, "train", "train_recoloured", seed=3)
    first = json.loads((tmp_path / "train_recoloured.json").read_text())
    pixels = {p.name: p.read_bytes() for p in (tmp_path / "recoloured" / "train_recoloured").iterdir()}
    recolour_split(tmp_path, "train", "train_recoloured", seed=3)  # reuses the images already written
    assert json.loads((tmp_path / "train_recoloured.json").read_text()) == first
    for path in (tmp_path / "recoloured" / "train_recoloured").iterdir():
        path.unlink()
    recolour_split(tmp_path, "train", "train_recoloured", seed=3)  # draws them again, the same
    assert {p.name: p.read_bytes() for p in (tmp_path / "recoloured" / "train_recoloured").iterdir()} == pixels


def test_recolour_split_needs_two_colour_words(tmp_path):
    (tmp_path / "s").mkdir()
    save_rgb(tmp_path / "s" / "rgb.png", np.zeros((64, 96, 3), np.uint8))
    save_mask(tmp_path / "s" / "mask_0.png", _square(5, 5))
    write_split([GroundingRecord("s/rgb.png", "s/mask_0.png", "the red apple", None,
                                 {"name": "apple", "color": "red"}, 2, name="apple")], tmp_path, "train")  # fmt: skip
    with pytest.raises(ValueError, match="at least two colour words"):
        recolour_split(tmp_path, "train", "train_recoloured")


def test_recolour_split_share_picks_a_subset_of_the_same_draws(tmp_path):
    _tiny_export(tmp_path)
    recolour_split(tmp_path, "train", "every", seed=3)
    images, _ = recolour_split(tmp_path, "train", "half", seed=3, share=0.5)
    every, half = ({(r.mask_path, r.text) for r in read_split(tmp_path, name)} for name in ("every", "half"))
    assert 0 <= images < 4 and half < every  # the same colours, on fewer objects
    with pytest.raises(ValueError, match="share must be in"):
        recolour_split(tmp_path, "train", "none", share=0.0)
    with pytest.raises(ValueError, match="out_split must differ"):
        recolour_split(tmp_path, "train", "train")
