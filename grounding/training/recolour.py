"""Recoloured copies of an exported split: each object drawn in another of the catalog's colours.

Most seen names come in one colour (every seen computer mouse is black), so a decoder trained on them learns
the name as a colour; the novel-instance split is mostly the same names in new colours (a white mouse, a
yellow apple). ``recolour_split`` adds, for every (image, target object) of a split, one copy of the image in
which that object alone is moved to another colour word's rendered appearance, and the target's queries
rewritten to match:

- a query without a colour word is kept as it is (the recolour changes nothing it says);
- a query with the target's colour word gets the new word, when the word occurs once in it and no other object
  in the scene has the target's name (so the new query still names one object);
- other objects' queries are not copied: their colour words may describe the object that changed.

A colour word's appearance is the mean CIELAB colour of the split's own objects with that word, measured on
their masks, so the new colour is what the renderer makes of it. The object's shading and print are kept: its
pixels are shifted in CIELAB by the difference of the means. The new colour is drawn uniformly from the other
words, seeded by the image and mask paths, so a run gives the same bytes whatever the order or worker count.
"""

from __future__ import annotations

import argparse
import re
import zlib
from collections import defaultdict
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
from tqdm import tqdm

from grounding.dataset import GroundingRecord, load_mask, load_rgb, read_split, save_rgb, write_split

MIN_OBJECT_PIXELS = 200  # smaller targets (mostly hidden) are not recoloured: their mean colour is noise
OUT_FOLDER = "recoloured"


def to_lab(rgb: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8 RGB -> float32 CIELAB (L in 0..100, a and b about -128..127)."""
    return cv2.cvtColor(rgb.astype(np.float32) / 255.0, cv2.COLOR_RGB2LAB)


def colour_appearance(
    data: Path, records: list[GroundingRecord], min_pixels: int = MIN_OBJECT_PIXELS
) -> dict[str, np.ndarray]:
    """Mean CIELAB colour of each colour word's objects in ``records`` of at least ``min_pixels`` pixels,
    each (image, object) counted once."""
    sums: dict[str, list[np.ndarray]] = defaultdict(list)
    seen: set[tuple[str, str]] = set()
    lab_path, lab = None, None
    for record in tqdm(records, desc="colour words", unit="record", leave=False):
        word = record.attributes.get("color")
        key = (record.rgb_path, record.mask_path)
        if word is None or key in seen:
            continue
        seen.add(key)
        mask = load_mask(data / record.mask_path).astype(bool)
        if mask.sum() < min_pixels:
            continue
        if record.rgb_path != lab_path:  # an export lists an image's records together
            lab_path, lab = record.rgb_path, to_lab(load_rgb(data / record.rgb_path))
        sums[word].append(lab[mask].mean(axis=0))
    if len(sums) < 2:
        raise ValueError(f"recolouring needs objects of at least two colour words, the split has {sorted(sums)}")
    return {word: np.mean(means, axis=0) for word, means in sorted(sums.items())}


def recolour_object(rgb: np.ndarray, mask: np.ndarray, target_lab: np.ndarray) -> np.ndarray:
    """``rgb`` with the pixels of ``mask`` shifted in CIELAB so that their mean becomes ``target_lab``."""
    mask = np.asarray(mask).astype(bool)
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise ValueError(f"rgb must be (H, W, 3) uint8, got {rgb.shape} {rgb.dtype}")
    if mask.shape != rgb.shape[:2]:
        raise ValueError(f"mask must be {rgb.shape[:2]}, got {mask.shape}")
    if not mask.any():
        raise ValueError("mask is empty: there is no object to recolour")
    pixels = to_lab(rgb[mask][None])[0]
    pixels += np.asarray(target_lab, np.float32) - pixels.mean(axis=0)
    pixels[:, 0] = np.clip(pixels[:, 0], 0.0, 100.0)
    out = rgb.copy()  # only the object's pixels go through CIELAB: the round trip would move the others by 1
    out[mask] = np.clip(np.rint(cv2.cvtColor(pixels[None], cv2.COLOR_LAB2RGB)[0] * 255.0), 0, 255).astype(np.uint8)
    return out


def _target_name(record: GroundingRecord) -> str:
    return record.name or record.attributes.get("name", "")


def _rewritten(record: GroundingRecord, old: str | None, new: str, name_is_unique: bool) -> GroundingRecord | None:
    """The record's copy for the recoloured image, or None when its query cannot follow the change."""
    word = record.attributes.get("color")
    if word is None:
        return record
    if word != old or not name_is_unique:
        return None
    pattern = re.compile(rf"\b{re.escape(word)}\b")
    if len(pattern.findall(record.text)) != 1:
        return None  # "the orange orange": which word is the colour is not known
    return replace(record, text=pattern.sub(new, record.text), attributes={**record.attributes, "color": new})


def recolour_split(
    data: str | Path,
    split: str,
    out_split: str,
    seed: int = 0,
    share: float = 1.0,
    min_pixels: int = MIN_OBJECT_PIXELS,
) -> tuple[int, int]:
    """Write ``data/<out_split>.json``: ``split``'s records plus recoloured copies (module docstring) of a
    ``share`` of its (image, object) pairs, drawn with the colours; objects under ``min_pixels`` are left.

    The images go to ``data/recoloured/<out_split>/``; an image already there is reused, so an interrupted
    run resumes. Returns (images added, records added).
    """
    if not 0.0 < share <= 1.0:
        raise ValueError(f"share must be in (0, 1], got {share}")
    if out_split == split:
        raise ValueError(f"out_split must differ from split ({split!r}): the split itself is kept as it is")
    data = Path(data)
    records = read_split(data, split)
    appearance = colour_appearance(data, records, min_pixels)
    by_target: dict[tuple[str, str], list[GroundingRecord]] = defaultdict(list)
    names_in_image: dict[str, list[str]] = defaultdict(list)
    for record in records:
        key = (record.rgb_path, record.mask_path)
        if key not in by_target:
            names_in_image[record.rgb_path].append(_target_name(record))
        by_target[key].append(record)
    out_dir = data / OUT_FOLDER / out_split
    out_dir.mkdir(parents=True, exist_ok=True)
    added: list[GroundingRecord] = []
    images = 0
    for (rgb_path, mask_path), group in tqdm(by_target.items(), desc="recolouring", unit="object"):
        old = next((r.attributes["color"] for r in group if "color" in r.attributes), None)
        choices = [word for word in appearance if word != old]
        rng = np.random.default_rng([seed, zlib.crc32(f"{rgb_path}|{mask_path}".encode())])
        new = choices[int(rng.integers(len(choices)))]
        if rng.random() >= share:
            continue
        unique = names_in_image[rgb_path].count(_target_name(group[0])) == 1
        copies = [c for c in (_rewritten(r, old, new, unique) for r in group) if c is not None]
        mask = load_mask(data / mask_path).astype(bool)
        if not copies or mask.sum() < min_pixels:
            continue
        stem = f"{Path(rgb_path).parent.name}_{Path(rgb_path).stem}_{Path(mask_path).stem}.png"
        image_path = out_dir / stem
        if not image_path.is_file():
            temporary = image_path.with_suffix(".tmp.png")
            save_rgb(temporary, recolour_object(load_rgb(data / rgb_path), mask, appearance[new]))
            temporary.replace(image_path)
        relative = image_path.relative_to(data).as_posix()
        added.extend(replace(c, rgb_path=relative) for c in copies)
        images += 1
    write_split([*records, *added], data, out_split)
    return images, len(added)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--data", type=Path, required=True, help="an export-dataset directory")
    parser.add_argument("--split", default="train", help="the split to copy (default train)")
    parser.add_argument(
        "--out-split", default="train_recoloured", help="the new split's name (default train_recoloured)"
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of the colour draws (default 0)")
    parser.add_argument(
        "--share", type=float, default=1.0, help="share of the (image, object) pairs recoloured (default 1)"
    )


def run(args: argparse.Namespace) -> int:
    images, added = recolour_split(args.data, args.split, args.out_split, args.seed, args.share)
    print(f"{args.data / args.out_split}.json: {added} recoloured records on {images} new images, plus {args.split}'s")
    return 0
