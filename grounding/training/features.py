"""A disk cache of the frozen backbone's outputs, so the decoder trains without re-running CLIP.

The backbone is frozen and training uses no image augmentation, so each image's activations (the
extract_layers blocks, float16) and its model input (for image-guided decoders) are computed once per
unique image file, each text embedding once per unique text, and each target (the mask resized to the
model input, soft values 0..255) once per unique mask file. A cache directory holds::

    images.npy (N_images, K, 1 + N, W) float16    inputs.npy (N_images, 3, S, S) float16
    texts.npy  (N_texts, C) float32               masks.npy  (N_masks, S, S) uint8
    index.npz  image_of, text_of, mask_of (N_records,)
    meta.json  written last; names the cache format, the image and text towers' fingerprints and the
               split file's digest
    text_states.npy (N_texts, L, W) float16, text_valid.npy (N_texts, L) bool: the text tower's token
               states, added to a cache the first time a ``text_tokens`` model asks for them

and is reused only when all four match. When only the text tower differs (a text tower tuned on a locked
image tower: ``pretrain-clip --lock-image``), only the text features are recomputed; otherwise the cache
is rebuilt. Size per image: K * (1 + N) * W * 2 bytes of
activations, e.g. 3.7 MB for ViT-B/16 at 352 px with K = 5, plus 6 * S * S bytes of input.
"""

from __future__ import annotations

import hashlib
import json
import shutil
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from tqdm import tqdm

from assets.folders import check_replaceable, replace_folder, staging_folder
from grounding.dataset import load_mask, load_rgb, read_split
from grounding.hifics_model import HiFiCS

CACHE_FORMAT = 3  # 2: model inputs cached, masks stored once per mask file; 3: image and text fingerprints


@dataclass(frozen=True)
class DecoderBatch:
    """One training batch: what ``HiFiCS.decode`` takes, and the targets of its logits."""

    activations: torch.Tensor  # (B, K, 1 + N, W) float32
    inputs: torch.Tensor | None  # (B, 3, S, S) normalised model input; None unless asked for
    texts: torch.Tensor  # (B, C) text embeddings
    targets: torch.Tensor  # (B, 1, S, S) in [0, 1]
    text_states: tuple[torch.Tensor, torch.Tensor] | None = None  # (B, L, W) float32, (B, L) bool; if asked for


@dataclass(frozen=True)
class FeatureCache:
    """Cached inputs and targets of one split; ``batch`` assembles decoder inputs for record indices."""

    images: np.ndarray  # (N_images, K, 1 + N, W) float16, memory-mapped
    inputs: np.ndarray  # (N_images, 3, S, S) float16 model inputs, memory-mapped
    texts: np.ndarray  # (N_texts, C) float32
    masks: np.ndarray  # (N_masks, S, S) uint8, memory-mapped
    image_of: np.ndarray  # (N_records,) index into images and inputs
    text_of: np.ndarray  # (N_records,) index into texts
    mask_of: np.ndarray  # (N_records,) index into masks
    text_states: np.ndarray | None = None  # (N_texts, L, W) float16 token states, when cached
    text_valid: np.ndarray | None = None  # (N_texts, L) bool, True at real tokens
    text_strings: tuple[str, ...] | None = None  # the text of each texts row; set by build_feature_cache

    def __len__(self) -> int:
        return len(self.image_of)

    def batch(
        self,
        indices: np.ndarray,
        device: str | torch.device = "cpu",
        with_inputs: bool = True,
        with_text_states: bool = False,
    ) -> DecoderBatch:
        """The decoder's inputs and targets for the records at ``indices``.

        ``with_inputs=False`` leaves out the model inputs (only image-guided decoders read them);
        ``with_text_states`` adds the text token states (only text-token decoders read them).
        """
        indices = np.asarray(indices)
        if with_text_states and (self.text_states is None or self.text_valid is None):
            raise ValueError("this cache holds no text token states: build it with a text_tokens model")

        def rows(array: np.ndarray, of: np.ndarray) -> torch.Tensor:
            return torch.from_numpy(np.ascontiguousarray(array[of[indices]])).to(device)

        return DecoderBatch(
            activations=rows(self.images, self.image_of).float(),
            inputs=rows(self.inputs, self.image_of).float() if with_inputs else None,
            texts=rows(self.texts, self.text_of),
            targets=rows(self.masks, self.mask_of).float().div_(255.0)[:, None],
            text_states=(rows(self.text_states, self.text_of).float(), rows(self.text_valid, self.text_of))
            if with_text_states
            else None,
        )


def _split_digest(data_dir: Path, split: str) -> str:
    return hashlib.blake2b((data_dir / f"{split}.json").read_bytes(), digest_size=16).hexdigest()


def _resize_masks(masks: list[np.ndarray], size: int) -> np.ndarray:
    # Soft targets (area-like averaging) as the public code's bilinear Resize of the mask image.
    out = []
    for mask in masks:
        tensor = torch.from_numpy(mask.astype(np.float32))[None, None]
        tensor = F.interpolate(tensor, size=(size, size), mode="bilinear", align_corners=False, antialias=True)
        out.append(np.rint(tensor[0, 0].clamp(0, 1).numpy() * 255).astype(np.uint8))
    return np.stack(out)


def _read_meta(cache_dir: Path) -> dict | None:
    meta_path = cache_dir / "meta.json"
    return json.loads(meta_path.read_text()) if meta_path.is_file() else None


def _images_match(meta: dict | None, image_fingerprint: str, split_digest: str) -> bool:
    return meta is not None and (meta.get("format"), meta.get("image_fingerprint"), meta.get("split_digest")) == (
        CACHE_FORMAT,
        image_fingerprint,
        split_digest,
    )


def load_feature_cache(
    cache_dir: str | Path, image_fingerprint: str, text_fingerprint: str, split_digest: str
) -> FeatureCache | None:
    """The cache in ``cache_dir`` if it was built for these towers and this split digest, else None."""
    cache_dir = Path(cache_dir)
    meta = _read_meta(cache_dir)
    if not _images_match(meta, image_fingerprint, split_digest) or meta.get("text_fingerprint") != text_fingerprint:
        return None
    index = np.load(cache_dir / "index.npz")
    has_states = (cache_dir / "text_states.npy").is_file() and (cache_dir / "text_valid.npy").is_file()
    return FeatureCache(
        text_states=np.load(cache_dir / "text_states.npy", mmap_mode="r") if has_states else None,
        text_valid=np.load(cache_dir / "text_valid.npy") if has_states else None,
        images=np.load(cache_dir / "images.npy", mmap_mode="r"),
        inputs=np.load(cache_dir / "inputs.npy", mmap_mode="r"),
        texts=np.load(cache_dir / "texts.npy"),
        masks=np.load(cache_dir / "masks.npy", mmap_mode="r"),
        image_of=index["image_of"],
        text_of=index["text_of"],
        mask_of=index["mask_of"],
    )


def build_feature_cache(
    model: HiFiCS,
    data_dir: str | Path,
    split: str,
    cache_dir: str | Path,
    batch_size: int = 8,
    progress: bool = True,
) -> FeatureCache:
    """Reuse the cache in ``cache_dir`` when it matches, else compute it (once per image and per text)."""
    if batch_size < 1:
        raise ValueError(f"batch_size must be >= 1, got {batch_size}")
    cache_dir, data_dir = Path(cache_dir), Path(data_dir)
    records = read_split(data_dir, split)
    image_fingerprint, text_fingerprint = model.image_fingerprint(), model.text_fingerprint()
    split_digest = _split_digest(data_dir, split)
    texts = list(dict.fromkeys(r.text for r in records))
    meta = _read_meta(cache_dir)
    if _images_match(meta, image_fingerprint, split_digest):
        if meta["text_fingerprint"] != text_fingerprint:
            _write_text_features(model, texts, cache_dir, meta, text_fingerprint)
        cached = load_feature_cache(cache_dir, image_fingerprint, text_fingerprint, split_digest)
        if model.config.text_tokens and cached.text_states is None:
            _add_text_states(model, texts, cache_dir)
            cached = load_feature_cache(cache_dir, image_fingerprint, text_fingerprint, split_digest)
        return replace(cached, text_strings=tuple(texts))
    # A cache for other towers or another split is rebuilt beside it and swapped in whole; a folder
    # that is not a cache (the user's files) is refused, never deleted.
    check_replaceable(cache_dir, "the feature cache", legacy_marker="meta.json")
    final_dir, cache_dir = cache_dir, staging_folder(cache_dir)
    try:
        _fill_feature_cache(model, data_dir, split, records, texts, cache_dir, batch_size, progress)
        meta = {
            "format": CACHE_FORMAT,
            "image_fingerprint": image_fingerprint,
            "text_fingerprint": text_fingerprint,
            "split_digest": split_digest,
            "arch": model.config.arch,
            "extract_layers": list(model.config.extract_layers),
            "input_size": model.config.input_size,
            "n_records": len(records),
            "n_images": len({r.rgb_path for r in records}),
            "n_texts": len(texts),
            "n_masks": len({r.mask_path for r in records}),
        }
        if model.config.text_tokens:
            _add_text_states(model, texts, cache_dir)
        (cache_dir / "meta.json").write_text(json.dumps(meta, indent=1))
    except BaseException:
        shutil.rmtree(cache_dir, ignore_errors=True)
        raise
    replace_folder(cache_dir, final_dir, "the feature cache", legacy_marker="meta.json")
    cached = load_feature_cache(final_dir, image_fingerprint, text_fingerprint, split_digest)
    return replace(cached, text_strings=tuple(texts))


def _fill_feature_cache(
    model: HiFiCS,
    data_dir: Path,
    split: str,
    records: list,
    texts: list[str],
    cache_dir: Path,
    batch_size: int,
    progress: bool,
) -> None:
    """Write the arrays and the index of ``records`` into the empty ``cache_dir`` (all but meta.json)."""
    image_paths = list(dict.fromkeys(r.rgb_path for r in records))
    mask_paths = list(dict.fromkeys(r.mask_path for r in records))
    image_row = {p: i for i, p in enumerate(image_paths)}
    text_row = {t: i for i, t in enumerate(texts)}
    mask_row = {p: i for i, p in enumerate(mask_paths)}
    images_of_mask: dict[str, set[str]] = {}  # a recoloured copy of an image shares the original's masks
    for record in records:
        images_of_mask.setdefault(record.mask_path, set()).add(record.rgb_path)
    image_shapes: dict[str, tuple[int, int]] = {}

    size = model.config.input_size
    tokens = 1 + model.grid[0] * model.grid[1]
    width = model.activation_width
    shape = (len(image_paths), len(model.config.extract_layers), tokens, width)
    images = np.lib.format.open_memmap(cache_dir / "images.npy", mode="w+", dtype=np.float16, shape=shape)
    inputs = np.lib.format.open_memmap(
        cache_dir / "inputs.npy", mode="w+", dtype=np.float16, shape=(len(image_paths), 3, size, size)
    )
    masks = np.lib.format.open_memmap(
        cache_dir / "masks.npy", mode="w+", dtype=np.uint8, shape=(len(mask_paths), size, size)
    )
    model.eval()
    bar = tqdm(total=len(image_paths) + len(mask_paths), desc=f"caching {split} features", disable=not progress)
    for start in range(0, len(image_paths), batch_size):
        chunk = image_paths[start : start + batch_size]
        rgbs = [load_rgb(data_dir / p) for p in chunk]
        image_shapes.update((p, rgb.shape[:2]) for p, rgb in zip(chunk, rgbs, strict=True))
        model_input = model.preprocess(rgbs)
        inputs[start : start + len(chunk)] = model_input.cpu().numpy().astype(np.float16)
        images[start : start + len(chunk)] = model.encode_image(model_input).cpu().numpy().astype(np.float16)
        bar.update(len(chunk))
    for start in range(0, len(mask_paths), batch_size):
        chunk = mask_paths[start : start + batch_size]
        chunk_masks = [load_mask(data_dir / p) for p in chunk]
        for path, mask in zip(chunk, chunk_masks, strict=True):
            for image in sorted(images_of_mask[path]):
                if mask.shape != image_shapes[image]:
                    raise ValueError(f"{path}: mask shape {mask.shape} differs from that of its image {image}")
        masks[start : start + len(chunk)] = _resize_masks(chunk_masks, size)
        bar.update(len(chunk))
    bar.close()
    images.flush()
    inputs.flush()
    masks.flush()
    np.save(cache_dir / "texts.npy", _text_features(model, texts))
    np.savez(
        cache_dir / "index.npz",
        image_of=np.array([image_row[r.rgb_path] for r in records], dtype=np.int64),
        text_of=np.array([text_row[r.text] for r in records], dtype=np.int64),
        mask_of=np.array([mask_row[r.mask_path] for r in records], dtype=np.int64),
    )
    del images, inputs, masks


def _text_features(model: HiFiCS, texts: list[str]) -> np.ndarray:
    return np.concatenate(
        [model.encode_text(texts[s : s + 64]).cpu().numpy() for s in range(0, len(texts), 64)]
    ).astype(np.float32)


def _write_text_features(model: HiFiCS, texts: list[str], cache_dir: Path, meta: dict, text_fingerprint: str) -> None:
    """Replace the text embeddings of a cache whose image activations still hold; the meta goes last."""
    for name in ("text_states.npy", "text_valid.npy"):  # the old tower's, so stale: re-added when asked for
        (cache_dir / name).unlink(missing_ok=True)
    np.save(cache_dir / "texts.partial.npy", _text_features(model, texts))
    (cache_dir / "texts.partial.npy").replace(cache_dir / "texts.npy")
    (cache_dir / "meta.json").write_text(json.dumps({**meta, "text_fingerprint": text_fingerprint}, indent=1))


def _add_text_states(model: HiFiCS, texts: list[str], cache_dir: Path) -> None:
    """Write the token states of ``texts`` (the cache's text rows, in order) next to the cache."""
    states, valid = zip(*(model.encode_text_states(texts[s : s + 64]) for s in range(0, len(texts), 64)), strict=True)
    # load_feature_cache reads the states only when both files exist: write the states, then the mask
    # under a temporary name, renamed once complete, so an interrupted write is redone, not read.
    np.save(cache_dir / "text_states.npy", torch.cat(states).cpu().numpy().astype(np.float16))
    np.save(cache_dir / "text_valid.partial.npy", torch.cat(valid).cpu().numpy())
    (cache_dir / "text_valid.partial.npy").replace(cache_dir / "text_valid.npy")
