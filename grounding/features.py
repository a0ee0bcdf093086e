"""A disk cache of the frozen backbone's outputs, so the decoder trains without re-running CLIP.

The backbone is frozen and training uses no image augmentation, so each image's activations (the
extract_layers blocks, float16) are computed once per unique image file and each text embedding once
per unique text; the targets (masks resized to the model input, soft values 0..255) are stored
beside them. A cache directory holds::

    images.npy (N_images, K, 1 + N, W) float16    texts.npy (N_texts, C) float32
    masks.npy  (N_records, S, S) uint8            index.npz image_of, text_of (N_records,)
    meta.json  written last; names the backbone fingerprint and the split file's digest

and is reused only when both match, rebuilt otherwise. Size: K * (1 + N) * W * 2 bytes per image, e.g.
3.7 MB for ViT-B/16 at 352 px with K = 5, 0.6 MB for a 256-wide ViT at 224 px.
"""

from __future__ import annotations

import hashlib
import json
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from tqdm import tqdm

from grounding.dataset import load_mask, load_rgb, read_split
from grounding.hifics import HiFiCS


@dataclass(frozen=True)
class FeatureCache:
    """Cached inputs and targets of one split; ``batch`` assembles decoder inputs for record indices."""

    images: np.ndarray  # (N_images, K, 1 + N, W) float16, memory-mapped
    texts: np.ndarray  # (N_texts, C) float32
    masks: np.ndarray  # (N_records, S, S) uint8, memory-mapped
    image_of: np.ndarray  # (N_records,) index into images
    text_of: np.ndarray  # (N_records,) index into texts

    def __len__(self) -> int:
        return len(self.image_of)

    def batch(self, indices: np.ndarray, device: str | torch.device = "cpu") -> tuple[torch.Tensor, ...]:
        """(activations float32, text embeddings, targets in [0, 1] of shape (B, 1, S, S)) for records."""
        indices = np.asarray(indices)
        activations = torch.from_numpy(np.ascontiguousarray(self.images[self.image_of[indices]])).float()
        texts = torch.from_numpy(np.ascontiguousarray(self.texts[self.text_of[indices]]))
        targets = torch.from_numpy(np.ascontiguousarray(self.masks[indices])).float().div_(255.0)[:, None]
        return activations.to(device), texts.to(device), targets.to(device)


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


def load_feature_cache(cache_dir: str | Path, fingerprint: str, split_digest: str) -> FeatureCache | None:
    """The cache in ``cache_dir`` if it was built for this backbone fingerprint and split digest, else None."""
    cache_dir = Path(cache_dir)
    meta_path = cache_dir / "meta.json"
    if not meta_path.is_file():
        return None
    meta = json.loads(meta_path.read_text())
    if meta.get("fingerprint") != fingerprint or meta.get("split_digest") != split_digest:
        return None
    index = np.load(cache_dir / "index.npz")
    return FeatureCache(
        images=np.load(cache_dir / "images.npy", mmap_mode="r"),
        texts=np.load(cache_dir / "texts.npy"),
        masks=np.load(cache_dir / "masks.npy", mmap_mode="r"),
        image_of=index["image_of"],
        text_of=index["text_of"],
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
    fingerprint, split_digest = model.backbone_fingerprint(), _split_digest(data_dir, split)
    cached = load_feature_cache(cache_dir, fingerprint, split_digest)
    if cached is not None:
        return cached
    if cache_dir.exists():
        shutil.rmtree(cache_dir)
    cache_dir.mkdir(parents=True)
    image_paths = list(dict.fromkeys(r.rgb_path for r in records))
    texts = list(dict.fromkeys(r.text for r in records))
    image_row = {p: i for i, p in enumerate(image_paths)}
    text_row = {t: i for i, t in enumerate(texts)}
    image_shapes: dict[str, tuple[int, int]] = {}

    size = model.config.input_size
    tokens = 1 + model.grid[0] * model.grid[1]
    width = model.clip.visual.transformer.width
    shape = (len(image_paths), len(model.config.extract_layers), tokens, width)
    images = np.lib.format.open_memmap(cache_dir / "images.npy", mode="w+", dtype=np.float16, shape=shape)
    masks = np.lib.format.open_memmap(
        cache_dir / "masks.npy", mode="w+", dtype=np.uint8, shape=(len(records), size, size)
    )
    model.eval()
    bar = tqdm(total=len(image_paths) + len(records), desc=f"caching {split} features", disable=not progress)
    for start in range(0, len(image_paths), batch_size):
        chunk = image_paths[start : start + batch_size]
        rgbs = [load_rgb(data_dir / p) for p in chunk]
        image_shapes.update((p, rgb.shape[:2]) for p, rgb in zip(chunk, rgbs, strict=True))
        images[start : start + len(chunk)] = model.encode_image(model.preprocess(rgbs)).cpu().numpy().astype(np.float16)
        bar.update(len(chunk))
    for start in range(0, len(records), batch_size):
        chunk = range(start, min(start + batch_size, len(records)))
        chunk_masks = [load_mask(data_dir / records[i].mask_path) for i in chunk]
        for i, mask in zip(chunk, chunk_masks, strict=True):
            if mask.shape != image_shapes[records[i].rgb_path]:
                raise ValueError(f"{records[i].mask_path}: mask shape {mask.shape} differs from its image's")
        masks[start : chunk.stop] = _resize_masks(chunk_masks, size)
        bar.update(len(chunk))
    bar.close()
    text_features = np.concatenate(
        [model.encode_text(texts[s : s + 64]).cpu().numpy() for s in range(0, len(texts), 64)]
    ).astype(np.float32)
    images.flush()
    masks.flush()
    np.save(cache_dir / "texts.npy", text_features)
    np.savez(
        cache_dir / "index.npz",
        image_of=np.array([image_row[r.rgb_path] for r in records], dtype=np.int64),
        text_of=np.array([text_row[r.text] for r in records], dtype=np.int64),
    )
    meta = {
        "fingerprint": fingerprint,
        "split_digest": split_digest,
        "arch": model.config.arch,
        "extract_layers": list(model.config.extract_layers),
        "input_size": size,
        "n_records": len(records),
        "n_images": len(image_paths),
        "n_texts": len(texts),
    }
    (cache_dir / "meta.json").write_text(json.dumps(meta, indent=1))
    del images, masks
    return load_feature_cache(cache_dir, fingerprint, split_digest)
