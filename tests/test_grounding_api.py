"""The light half of ``grounding``: registry, oracle, metrics, dataset format and eval-grounder (no torch model)."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys

import numpy as np
import pytest

import grounding
from grounding import dataset, evaluate, metrics
from grounding.base import check_mask
from grounding.dataset import GroundingRecord


def _write_toy_split(root, split="test", n=3):
    """n 8x10 images, each with a 0/1 target mask, and their split file."""
    records = []
    for i in range(n):
        rgb = np.full((8, 10, 3), 120, np.uint8)
        mask = np.zeros((8, 10), bool)
        mask[1 : 3 + i, 2:6] = True
        rgb[mask] = (200, 30, 30)
        dataset.save_rgb(root / f"{split}_{i}.png", rgb)
        dataset.save_mask(root / f"{split}_{i}_mask.png", mask)
        dataset.save_depth(root / f"{split}_{i}_depth.npy", np.full((8, 10), 0.5, np.float32))
        attributes = {"name": "square", "color": "red"} if i else {"name": "square"}
        records.append(
            GroundingRecord(
                rgb_path=f"{split}_{i}.png",
                mask_path=f"{split}_{i}_mask.png",
                text="the red square" if i else "the square",
                depth_path=f"{split}_{i}_depth.npy",
                attributes=attributes,
                count=len(attributes),
                level=1,
                category="toy",
                name="square",
                seed=i,
            )
        )
    dataset.write_split(records, root, split)
    return records


def test_import_stays_light():
    code = "import sys, grounding; assert 'torch' not in sys.modules and 'open_clip' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True, cwd=str(__import__("pathlib").Path(__file__).parents[1]))


def test_registry_names_plugins_and_errors():
    assert {"oracle", "hifics"} <= set(grounding.available_grounders())
    assert isinstance(grounding.load_grounder("oracle"), grounding.OracleGrounder)
    assert isinstance(grounding.load_grounder("grounding.oracle:OracleGrounder"), grounding.OracleGrounder)
    with pytest.raises(ValueError, match="unknown grounder 'nope'; known: .*hifics.*oracle"):
        grounding.load_grounder("nope")
    with pytest.raises(ValueError, match="cannot import module"):
        grounding.load_grounder("no_such_package.module:Thing")
    with pytest.raises(ValueError, match="has no attribute 'Missing'"):
        grounding.load_grounder("grounding.oracle:Missing")
    with pytest.raises(ValueError, match="dict, which has no callable predict method"):
        grounding.load_grounder("builtins:dict")
    with pytest.raises(ValueError, match="already registered"):
        grounding.register_grounder("oracle", grounding.OracleGrounder)
    with pytest.raises(ValueError, match="needs checkpoint=PATH"):
        grounding.load_grounder("hifics")


PLUGIN_SOURCE = """
import numpy as np


class PredictOnly:
    \"\"\"The README's minimal plug-in: predict and nothing else.\"\"\"

    def __init__(self, fill=True):
        self.fill = fill

    def predict(self, rgb, query, depth=None, camera=None):
        return np.full(rgb.shape[:2], self.fill)


class PredictNotCallable:
    predict = "not a method"


class SlottedPredictOnly:
    __slots__ = ()

    def predict(self, rgb, query, depth=None, camera=None):
        return np.ones(rgb.shape[:2], bool)


class PrivilegedPredictOnly:
    uses_target_mask = True

    def predict(self, rgb, query, depth=None, camera=None, *, target_mask=None):
        return np.asarray(target_mask, bool)
"""


def test_a_plugin_needs_only_predict(tmp_path, monkeypatch):
    (tmp_path / "predict_only_plugin.py").write_text(PLUGIN_SOURCE)
    monkeypatch.syspath_prepend(str(tmp_path))
    grounder = grounding.load_grounder("predict_only_plugin:PredictOnly", fill=True)
    # wrapped, not patched: the plug-in's own object inside an adapter that reads its attributes
    assert isinstance(grounder, grounding.PredictAdapter) and type(grounder.wrapped).__name__ == "PredictOnly"
    assert not hasattr(grounder.wrapped, "predict_batch") and grounder.fill is True
    assert grounding.base.grounder_name(grounder) == "PredictOnly"
    assert isinstance(grounder, grounding.Grounder)
    rgbs = [np.zeros((4, 5, 3), np.uint8), np.zeros((2, 3, 3), np.uint8)]
    masks = grounder.predict_batch(rgbs, ["a", "b"])
    assert [m.shape for m in masks] == [(4, 5), (2, 3)] and all(m.all() for m in masks)
    grounder.fill = False  # set on the plug-in
    assert grounder.wrapped.fill is False and not grounder.predict(rgbs[0], "a").any()
    with pytest.raises(ValueError, match="one entry per image"):  # the loop over predict checks the batch
        grounder.predict_batch(rgbs, ["a", "b"], depths=[None])
    with pytest.raises(ValueError, match="PredictNotCallable, which has no callable predict method"):
        grounding.load_grounder("predict_only_plugin:PredictNotCallable")
    slotted = grounding.load_grounder("predict_only_plugin:SlottedPredictOnly")  # nothing to patch: it works
    assert [m.shape for m in slotted.predict_batch(rgbs, ["a", "b"])] == [(4, 5), (2, 3)]
    privileged = grounding.load_grounder("predict_only_plugin:PrivilegedPredictOnly")
    assert grounding.uses_ground_truth(privileged) and not grounding.uses_ground_truth(grounder)
    truth = [np.eye(4, 5, dtype=bool), np.zeros((2, 3), bool)]
    masks = privileged.predict_batch(rgbs, ["a", "b"], target_masks=truth)
    assert all(np.array_equal(m, t) for m, t in zip(masks, truth, strict=True))


def test_one_base_implements_either_method():
    rgbs = [np.zeros((4, 5, 3), np.uint8), np.zeros((2, 3, 3), np.uint8)]

    class Batched(grounding.Grounder):
        def __init__(self):
            self.calls = 0

        def predict_batch(self, rgbs, queries, depths=None, cameras=None):
            self.calls += 1
            return [np.ones(rgb.shape[:2], bool) for rgb in rgbs]

    class PerImage(grounding.Grounder):
        def predict(self, rgb, query, depth=None, camera=None):
            return np.zeros(rgb.shape[:2], bool)

    batched = Batched()
    assert batched.predict(rgbs[0], "a").all() and batched.calls == 1  # predict: a batch of one
    assert [m.shape for m in PerImage().predict_batch(rgbs, ["a", "b"])] == [(4, 5), (2, 3)]  # the loop
    with pytest.raises(ValueError, match="queries must be a sequence of 2 strings"):
        PerImage().predict_batch(rgbs, ["a"])

    class Neither(grounding.Grounder):
        pass

    with pytest.raises(NotImplementedError, match="Neither must implement predict_batch"):
        Neither().predict(rgbs[0], "a")
    assert grounding.BaseGrounder is grounding.Grounder  # the deprecated name of the base
    assert type(grounding.load_grounder("oracle")) is grounding.OracleGrounder  # a Grounder is not wrapped


def test_check_mask_accepts_binary_and_says_what_is_wrong():
    shape = (3, 4)
    for good in (np.ones(shape, bool), np.ones(shape, np.uint8), np.ones(shape, np.int64), np.ones(shape, np.float32)):
        mask = check_mask(good, shape)
        assert mask.dtype == bool and mask.all()
    probabilities = np.full(shape, 0.5)
    with pytest.raises(ValueError, match="the_mask holds values strictly between 0 and 1.*must threshold it"):
        check_mask(probabilities, shape, "the_mask")


def test_register_grounder_callable():
    name = "test-constant-empty"
    grounding.register_grounder(name, lambda fill=False: _ConstantGrounder(fill), overwrite=True)
    assert name in grounding.available_grounders()
    mask = grounding.load_grounder(name, fill=True).predict(np.zeros((4, 5, 3), np.uint8), "anything")
    assert mask.shape == (4, 5) and mask.dtype == bool and mask.all()


class _ConstantGrounder(grounding.BaseGrounder):
    def __init__(self, fill: bool):
        self.fill = fill

    def predict(self, rgb, query, depth=None, camera=None):
        return np.full(rgb.shape[:2], self.fill)


def test_oracle_returns_the_given_mask_and_needs_it():
    oracle = grounding.OracleGrounder()
    rgb = np.zeros((6, 7, 3), np.uint8)
    target = np.zeros((6, 7), np.uint8)
    target[2:4, 1:5] = 1
    mask = oracle.predict(rgb, "the cup", target_mask=target)
    assert mask.dtype == bool and mask.shape == (6, 7) and np.array_equal(mask, target.astype(bool))
    target[0, 0] = 1
    assert not mask[0, 0], "the oracle must return a copy"
    with pytest.raises(ValueError, match="needs the ground-truth mask"):
        oracle.predict(rgb, "the cup")
    with pytest.raises(ValueError, match=r"image's shape \(6, 7\)"):
        oracle.predict(rgb, "the cup", target_mask=np.zeros((7, 6), bool))
    with pytest.raises(ValueError, match="rgb must be uint8"):
        oracle.predict(rgb.astype(np.float32), "the cup", target_mask=target)
    with pytest.raises(ValueError, match="query must be a non-empty string"):
        oracle.predict(rgb, " ", target_mask=target)
    batch = oracle.predict_batch([rgb, rgb], ["a", "b"], target_masks=[target, 1 - target])
    assert [m.sum() for m in batch] == [target.sum(), 42 - target.sum()]
    with pytest.raises(ValueError, match="one per image"):
        oracle.predict_batch([rgb, rgb], ["a", "b"], target_masks=[target])


def test_metrics_definitions():
    a = np.zeros((4, 4), bool)
    b = a.copy()
    assert metrics.mask_iou(a, b) == 1.0  # both empty: exactly right
    b[0, :2] = True
    assert metrics.mask_iou(a, b) == 0.0
    a[0, 1:3] = True  # overlap 1 pixel, union 3
    assert metrics.mask_iou(a, b) == pytest.approx(1 / 3)
    with pytest.raises(ValueError, match="same shape"):
        metrics.mask_iou(a, b[:3])
    with pytest.raises(ValueError, match="pred must be a bool mask"):
        metrics.mask_iou(a * 2, b)
    ious = [0.5, 0.65, 0.95, 0.1]
    assert metrics.precision_at(ious) == {50: 0.75, 60: 0.5, 70: 0.25, 80: 0.25, 90: 0.25}
    scores = metrics.summarize(ious, counts=[1, 2, 2, 0], attributes=[{"name": "x"}, ["name", "color"], ["color"], []])
    assert scores.n == 4 and scores.miou == pytest.approx(0.55)
    assert scores.iou_by_count == {1: 0.5, 2: pytest.approx(0.8)}
    assert scores.iou_by_attribute == {"color": pytest.approx(0.8), "name": pytest.approx(0.575)}
    assert json.loads(json.dumps(scores.to_json()))["precision"]["50"] == 0.75
    assert "mIoU = 55.00" in scores.format()
    with pytest.raises(ValueError, match="at least one"):
        metrics.mean_iou([])
    with pytest.raises(ValueError, match=r"in \[0, 1\]"):
        metrics.mean_iou([1.5])


def test_split_round_trip_and_validation(tmp_path):
    records = _write_toy_split(tmp_path, "val")
    assert dataset.read_split(tmp_path, "val") == records
    assert dataset.available_splits(tmp_path) == ["val"]
    raw = json.loads((tmp_path / "val.json").read_text())
    assert {
        "rgb_path",
        "mask_path",
        "text",
        "depth_path",
        "attributes",
        "count",
        "level",
        "category",
        "name",
        "seed",
        "split",
        "view",
    } == set(raw[0])
    item = dataset.GroundingDataset(tmp_path, "val", with_depth=True)[2]
    assert item["rgb"].shape == (8, 10, 3) and item["mask"].sum() == 16 and item["depth"].dtype == np.float32
    assert item["text"] == "the red square"

    # The HiFi-CS repository's three-key records read as they are.
    (tmp_path / "legacy.json").write_text(json.dumps([{k: raw[0][k] for k in ("rgb_path", "mask_path", "text")}]))
    assert dataset.read_split(tmp_path, "legacy")[0].count == 0

    with pytest.raises(FileNotFoundError, match=r"no split 'train' .*\['legacy', 'val'\]"):
        dataset.read_split(tmp_path, "train")
    with pytest.raises(ValueError, match="split must be a name"):
        dataset.read_split(tmp_path, "../val")
    for bad, message in (
        ({**raw[0], "count": 3}, "count must equal len"),
        ({**raw[0], "rgb_path": "/abs/x.png"}, "relative POSIX path"),
        ({**raw[0], "rgb_path": "missing.png"}, "rgb_path 'missing.png' is not a file"),
        ({**raw[0], "colour": "red"}, r"unknown keys \['colour'\]"),
        ({k: v for k, v in raw[0].items() if k != "text"}, r"missing keys \['text'\]"),
        ({**raw[0], "level": -1}, "level must be a non-negative int"),
    ):
        (tmp_path / "bad.json").write_text(json.dumps([bad]))
        with pytest.raises(ValueError, match=message):
            dataset.read_split(tmp_path, "bad")
    with pytest.raises(ValueError, match="is not a file"):
        dataset.write_split([GroundingRecord("nope.png", "nope_mask.png", "x")], tmp_path, "bad")
    with pytest.raises(ValueError, match="at least one record"):
        dataset.write_split([], tmp_path, "empty")


def test_eval_grounder_cli_with_oracle(tmp_path, capsys):
    _write_toy_split(tmp_path, "test")
    out = tmp_path / "report.json"
    assert evaluate.main(["--data", str(tmp_path), "--grounder", "oracle", "--out", str(out), "--no-progress"]) == 0
    report = json.loads(out.read_text())
    assert report["scores"]["miou"] == 1.0 and report["scores"]["precision"]["90"] == 1.0
    assert report["scores"]["iou_by_count"] == {"1": 1.0, "2": 1.0}
    assert len(report["samples"]) == 3
    assert "mIoU = 100.00" in capsys.readouterr().out


class _FixedRegion(grounding.BaseGrounder):
    """Predicts the first ``columns`` columns of every image, whatever the query."""

    def __init__(self, columns: int):
        self.columns = columns

    def predict(self, rgb, query, depth=None, camera=None):
        mask = np.zeros(rgb.shape[:2], bool)
        mask[:, : self.columns] = True
        return mask


def test_eval_reports_whether_the_prediction_fell_on_the_target(tmp_path):
    rgb = np.full((8, 10, 3), 120, np.uint8)
    left, right = np.zeros((8, 10), bool), np.zeros((8, 10), bool)
    left[2:5, 1:4], right[2:6, 6:9] = True, True
    dataset.save_rgb(tmp_path / "scene.png", rgb)
    records = []
    for name, mask in (("left", left), ("right", right)):
        dataset.save_mask(tmp_path / f"{name}.png", mask)
        records.append(GroundingRecord("scene.png", f"{name}.png", f"the square on the {name}"))
    dataset.write_split(records, tmp_path, "test")
    report = evaluate.evaluate_grounder(_FixedRegion(5), tmp_path, "test", progress=False)
    assert report.picked == [True, False]
    assert report.scores.target_picked == 0.5 and report.scores.iou_when_picked == pytest.approx(9 / 40)
    assert "target picked = 50.00 %" in report.scores.format()
    assert [s["picked"] for s in report.to_json()["samples"]] == [True, False]
    # The whole image covers the larger right square most. A limit of 1 record must not hide it.
    assert evaluate.evaluate_grounder(_FixedRegion(10), tmp_path, "test", limit=1, progress=False).picked == [False]

    assert report.by_level == {}  # records without a level get no per-level figures
    leveled = [dataclasses.replace(r, level=level) for r, level in zip(records, (1, 3), strict=True)]
    dataset.write_split(leveled, tmp_path, "test")
    by_level = evaluate.evaluate_grounder(_FixedRegion(5), tmp_path, "test", progress=False).by_level
    assert sorted(by_level) == [1, 3] and by_level[1].n == by_level[3].n == 1
    assert by_level[1].target_picked == 1.0 and by_level[3].target_picked == 0.0
    assert by_level[1].miou == pytest.approx(9 / 40) and by_level[3].miou == 0.0

    assert metrics.picked_object(right, [left, right]) == 1
    assert metrics.picked_object(np.zeros((8, 10), bool), [left, right]) is None
    with pytest.raises(ValueError, match=r"object_masks\[1\] has shape \(8, 9\)"):
        metrics.picked_object(left, [left, right[:, :9]])
    with pytest.raises(ValueError, match="one entry per IoU"):
        metrics.summarize([0.5, 0.2], picked=[True])
