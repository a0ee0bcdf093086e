"""The grounding dataset format: one JSON list of records per split, beside the image files it names.

Layout of a data directory (what ``hifics-sim export-dataset`` writes)::

    DATA/train.json  DATA/val.json  DATA/test.json     # one list of records per split
    DATA/<any sub-folders>/*.png, *.npy                # the files the records name, by relative path

A record holds the HiFi-CS repository's keys ``rgb_path``, ``mask_path`` and ``text`` (so its
loaders read our splits unchanged, with the data directory as their ``./datasets``), plus
``depth_path``, ``attributes``, ``count``, ``level``, ``category``, ``name``, ``seed``, ``split``
(the target's object split: ``seen``, ``novel-instance`` or ``novel-class``) and ``view`` (the wrist
camera's view of the image: ``top``, ``front``, ``back``, ``left`` or ``right``, as
``hifics_sim.views.VIEW_NAMES``; None in files written before views were exported, which were all
top views). Files:
RGB as 8-bit RGB PNG; mask as 8-bit greyscale PNG, 255 on the referred object and 0 elsewhere
(read back as ``> 127``); depth as float32 ``.npy`` in metres (planar z). Paths are relative
POSIX paths inside the data directory.

This module needs numpy and pillow only: ``GroundingDataset`` is a map-style dataset (``__len__``
and ``__getitem__``) that ``torch.utils.data.DataLoader`` batches as is.
"""

from __future__ import annotations

import json
import os
import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath

import numpy as np
from PIL import Image

_SPLIT_NAME = re.compile(r"^[A-Za-z0-9_-]+$")


@dataclass(frozen=True)
class GroundingRecord:
    """One (image, query, mask) sample; paths are relative to the data directory."""

    rgb_path: str
    mask_path: str
    text: str
    depth_path: str | None = None
    attributes: dict[str, str] = field(default_factory=dict)  # attribute name -> value as in text
    count: int = 0  # the paper's A: len(attributes), the object noun counting as one; 0 = unknown
    level: int | None = None  # scene level (1..3) when the sample comes from the simulator
    category: str | None = None  # the target's category
    name: str | None = None  # the target's name
    seed: int | None = None  # the scene seed
    split: str | None = None  # the target's object split (assets.SPLITS)
    view: str | None = None  # the image's wrist-camera view (top, front, back, left, right); None = top

    def __post_init__(self) -> None:
        for key in ("rgb_path", "mask_path", "depth_path"):
            value = getattr(self, key)
            if value is None and key == "depth_path":
                continue
            _check_relative_path(key, value)
        if not isinstance(self.text, str) or not self.text.strip():
            raise ValueError(f"text must be a non-empty string, got {self.text!r}")
        if not isinstance(self.attributes, dict) or not all(
            isinstance(k, str) and k and isinstance(v, str) for k, v in self.attributes.items()
        ):
            raise ValueError(f"attributes must map attribute names to value strings, got {self.attributes!r}")
        if not isinstance(self.count, int) or isinstance(self.count, bool) or self.count < 0:
            raise ValueError(f"count must be a non-negative int, got {self.count!r}")
        if self.attributes and self.count != len(self.attributes):
            raise ValueError(f"count must equal len(attributes) = {len(self.attributes)}, got {self.count}")
        for key in ("level", "seed"):
            value = getattr(self, key)
            if value is not None and (not isinstance(value, int) or isinstance(value, bool) or value < 0):
                raise ValueError(f"{key} must be a non-negative int or None, got {value!r}")
        for key in ("category", "name", "split", "view"):
            value = getattr(self, key)
            if value is not None and not isinstance(value, str):
                raise ValueError(f"{key} must be a string or None, got {value!r}")

    def to_json(self) -> dict:
        return {
            "rgb_path": self.rgb_path,
            "mask_path": self.mask_path,
            "text": self.text,
            "depth_path": self.depth_path,
            "attributes": dict(self.attributes),
            "count": self.count,
            "level": self.level,
            "category": self.category,
            "name": self.name,
            "seed": self.seed,
            "split": self.split,
            "view": self.view,
        }

    @classmethod
    def from_json(cls, data: object, where: str = "record") -> GroundingRecord:
        if not isinstance(data, dict):
            raise ValueError(f"{where} must be a JSON object, got {type(data).__name__}")
        known = {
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
        }
        unknown = sorted(set(data) - known)
        missing = sorted({"rgb_path", "mask_path", "text"} - set(data))
        if unknown or missing:
            raise ValueError(f"{where}: unknown keys {unknown}, missing keys {missing} (known: {sorted(known)})")
        try:
            return cls(**{**data, "attributes": data.get("attributes") or {}, "count": data.get("count") or 0})
        except ValueError as error:
            raise ValueError(f"{where}: {error}") from error


def _check_relative_path(key: str, value: object) -> None:
    if not isinstance(value, str) or not value:
        raise ValueError(f"{key} must be a non-empty relative path string, got {value!r}")
    path = PurePosixPath(value)
    if "\\" in value or path.is_absolute() or ".." in path.parts:
        raise ValueError(f"{key} must be a relative POSIX path inside the data directory, got {value!r}")


def _check_split_name(split: str) -> None:
    if not isinstance(split, str) or not _SPLIT_NAME.match(split):
        raise ValueError(f"split must be a name of letters, digits, '_' or '-' (e.g. 'train'), got {split!r}")


def _check_files(records: Sequence[GroundingRecord], data_dir: Path, where: str) -> None:
    for index, record in enumerate(records):
        for key in ("rgb_path", "mask_path", "depth_path"):
            value = getattr(record, key)
            if value is not None and not (data_dir / value).is_file():
                raise ValueError(f"{where} record {index}: {key} {value!r} is not a file under {data_dir}")


def write_split(records: Iterable[GroundingRecord], out_dir: str | Path, split: str) -> Path:
    """Write ``out_dir/<split>.json`` after checking every file the records name exists; returns its path."""
    _check_split_name(split)
    out_dir = Path(out_dir)
    records = list(records)
    if not records:
        raise ValueError(f"split {split!r} must have at least one record")
    for index, record in enumerate(records):
        if not isinstance(record, GroundingRecord):
            raise ValueError(f"records[{index}] must be a GroundingRecord, got {type(record).__name__}")
    _check_files(records, out_dir, f"split {split!r}")
    path = out_dir / f"{split}.json"
    temporary = path.with_suffix(".json.tmp")
    temporary.write_text(json.dumps([r.to_json() for r in records], indent=1) + "\n")
    os.replace(temporary, path)  # a reader never sees a half-written split
    return path


def available_splits(data_dir: str | Path) -> list[str]:
    """The split names in ``data_dir`` (its ``*.json`` files), sorted."""
    return sorted(p.stem for p in Path(data_dir).glob("*.json") if _SPLIT_NAME.match(p.stem))


def read_split(data_dir: str | Path, split: str) -> list[GroundingRecord]:
    """Read and validate ``data_dir/<split>.json``; every file it names must exist."""
    _check_split_name(split)
    data_dir = Path(data_dir)
    path = data_dir / f"{split}.json"
    if not path.is_file():
        raise FileNotFoundError(f"no split {split!r} in {data_dir} (splits there: {available_splits(data_dir)})")
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as error:
        raise ValueError(f"{path} is not valid JSON: {error}") from error
    if not isinstance(data, list) or not data:
        raise ValueError(f"{path} must hold a non-empty JSON list of records")
    records = [GroundingRecord.from_json(item, f"{path} record {i}") for i, item in enumerate(data)]
    _check_files(records, data_dir, str(path))
    return records


def view_suffix(view: str) -> str:
    """File-name suffix of a view's files: none for the top view (the files of a one-view export)."""
    return "" if view == "top" else f"_{view}"


def save_rgb(path: str | Path, rgb: np.ndarray) -> None:
    rgb = np.asarray(rgb)
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise ValueError(f"rgb must be (H, W, 3) uint8, got {rgb.shape} {rgb.dtype}")
    Image.fromarray(rgb, mode="RGB").save(path)


def save_mask(path: str | Path, mask: np.ndarray) -> None:
    mask = np.asarray(mask)
    if mask.ndim != 2 or (mask.dtype != np.bool_ and not np.isin(mask, (0, 1)).all()):
        raise ValueError(f"mask must be (H, W) bool or 0/1, got {mask.shape} {mask.dtype}")
    Image.fromarray(np.where(mask.astype(bool), 255, 0).astype(np.uint8), mode="L").save(path)


def save_depth(path: str | Path, depth: np.ndarray) -> None:
    depth = np.asarray(depth)
    if depth.ndim != 2 or depth.dtype != np.float32:
        raise ValueError(f"depth must be (H, W) float32 metres, got {depth.shape} {depth.dtype}")
    np.save(path, depth)


def load_rgb(path: str | Path) -> np.ndarray:
    with Image.open(path) as image:
        return np.array(image.convert("RGB"))  # writable, unlike np.asarray of a PIL image


def load_mask(path: str | Path) -> np.ndarray:
    with Image.open(path) as image:
        return np.asarray(image.convert("L")) > 127


def load_depth(path: str | Path) -> np.ndarray:
    depth = np.load(path)
    if depth.ndim != 2 or depth.dtype != np.float32:
        raise ValueError(f"{path} must hold an (H, W) float32 depth image, got {depth.shape} {depth.dtype}")
    return depth


class GroundingDataset:
    """Map-style dataset over one split: item ``i`` is ``{"rgb", "mask", "text", "index"}`` (+ ``"depth"``).

    ``rgb`` is (H, W, 3) uint8, ``mask`` (H, W) bool at the image's resolution. With
    ``with_depth=True`` every record must name a depth file and items gain ``"depth"`` (H, W) float32.
    """

    def __init__(self, data_dir: str | Path, split: str, with_depth: bool = False):
        self.data_dir = Path(data_dir)
        self.split = split
        self.records = read_split(self.data_dir, split)
        self.with_depth = with_depth
        if with_depth:
            lacking = [i for i, r in enumerate(self.records) if r.depth_path is None]
            if lacking:
                raise ValueError(f"with_depth=True but records {lacking[:10]} of split {split!r} have no depth_path")

    def __len__(self) -> int:
        return len(self.records)

    def __getitem__(self, index: int) -> dict:
        record = self.records[index]
        rgb = load_rgb(self.data_dir / record.rgb_path)
        mask = load_mask(self.data_dir / record.mask_path)
        if mask.shape != rgb.shape[:2]:
            raise ValueError(f"{record.mask_path}: mask shape {mask.shape} differs from its image {rgb.shape[:2]}")
        item = {"rgb": rgb, "mask": mask, "text": record.text, "index": index}
        if self.with_depth:
            item["depth"] = load_depth(self.data_dir / record.depth_path)
        return item
