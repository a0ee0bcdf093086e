"""What every ``transformers`` grounder shares: the import, the device, loading weights with one clear
error when they cannot be had, and boxes in pixels."""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any

import numpy as np

DEVICES = ("auto", "cpu", "cuda")
ZOO_EXTRA = "pip install -e '.[zoo]'"


class WeightsUnavailableError(ValueError):
    """A checkpoint that is neither a local folder nor in the Hugging Face cache, with no hub to fetch it from."""


def require_transformers():
    """The ``transformers`` module, or ImportError naming the extra that brings it."""
    try:
        import transformers
    except ImportError as error:
        raise ImportError(f"the model-zoo grounders need Hugging Face transformers: {ZOO_EXTRA}") from error
    return transformers


def resolve_device(device: str) -> str:
    """``device`` checked; "auto" is "cuda" when a GPU is visible to torch, else "cpu".

    Raises:
        ValueError: ``device`` is not one of ``DEVICES`` (or a ``cuda:N``), or is cuda without a GPU.
    """
    import torch

    if not isinstance(device, str) or not (device in DEVICES or device.startswith("cuda:")):
        raise ValueError(f"device must be one of {DEVICES} or 'cuda:N', got {device!r}")
    if device == "auto":
        return "cuda" if torch.cuda.is_available() else "cpu"
    if device.startswith("cuda") and not torch.cuda.is_available():
        raise ValueError(f"device {device!r} asked for, but torch sees no CUDA GPU here; use device=cpu")
    return device


def load_pretrained(loader: Callable[..., Any], checkpoint: str, grounder: str, what: str = "checkpoint") -> Any:
    """``loader(checkpoint)`` (a ``from_pretrained``), with a missing-weights failure said in one line.

    Args:
        loader: e.g. ``SamModel.from_pretrained``.
        checkpoint: a hub id or a local folder written by ``save_pretrained``.
        grounder: the grounder's registered name, for the message.
        what: the argument that names the checkpoint (``checkpoint``, ``detector``, ``segmenter``).

    Raises:
        WeightsUnavailableError: the weights are neither in that folder nor in the cache, and cannot be
            downloaded here; the message says how to get them.
    """
    if not isinstance(checkpoint, str) or not checkpoint:
        raise ValueError(f"grounder {grounder!r}: {what} must be a hub id or a folder, got {checkpoint!r}")
    local = os.path.isdir(os.path.expanduser(checkpoint))
    try:
        return loader(os.path.expanduser(checkpoint) if local else checkpoint)
    except OSError as error:  # transformers raises OSError (or a subclass) for every "cannot find the files"
        if local:
            raise WeightsUnavailableError(
                f"grounder {grounder!r}: {what} folder {checkpoint!r} holds no loadable model "
                f"(save it with save_pretrained): {' '.join(str(error).split())[:200]}"
            ) from None
        raise WeightsUnavailableError(
            f"grounder {grounder!r}: {what} {checkpoint!r} is not in the Hugging Face cache "
            f"({_cache_dir()}) and cannot be downloaded here; on a machine with internet run "
            f"`hf download {checkpoint}` and copy the cache (or set HF_HOME), or pass a folder written by "
            f"save_pretrained: --grounder-arg {grounder}:{what}=/path/to/folder"
        ) from None


def _cache_dir() -> str:
    try:
        from huggingface_hub.constants import HF_HUB_CACHE

        return str(HF_HUB_CACHE)
    except ImportError:
        return os.environ.get("HF_HOME", "~/.cache/huggingface")


def is_cached(checkpoint: str) -> bool:
    """Whether ``checkpoint`` is a local folder or has a config in the Hugging Face cache (no network)."""
    if os.path.isdir(os.path.expanduser(checkpoint)):
        return True
    try:
        from huggingface_hub import try_to_load_from_cache
    except ImportError:
        return False
    found = try_to_load_from_cache(checkpoint, "config.json")
    return isinstance(found, str)


def normalised_boxes_to_pixels(boxes: np.ndarray, width: int, height: int) -> np.ndarray:
    """(N, 4) boxes as (cx, cy, w, h) fractions of the image -> (N, 4) pixel corners (x0, y0, x1, y1).

    Pixel coordinates are continuous: pixel (u, v) covers [u, u + 1) x [v, v + 1), so a box spanning the
    whole image is (0, 0, width, height). Corners are clipped to the image.
    """
    boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    cx, cy, w, h = boxes.T
    corners = np.stack([(cx - w / 2) * width, (cy - h / 2) * height, (cx + w / 2) * width, (cy + h / 2) * height], 1)
    return np.clip(corners, 0.0, [width, height, width, height])


def box_mask(box: np.ndarray, height: int, width: int) -> np.ndarray:
    """The (H, W) bool mask of the pixels whose centres lie in the pixel box (x0, y0, x1, y1)."""
    x0, y0, x1, y1 = (float(v) for v in box)
    u = np.arange(width) + 0.5
    v = np.arange(height) + 0.5
    return ((v >= y0) & (v < y1))[:, None] & ((u >= x0) & (u < x1))[None, :]


def check_threshold(value: float, name: str) -> float:
    """``value`` as a float in (0, 1], the range of a detector's sigmoid score; else ValueError naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0.0 < value <= 1.0:
        raise ValueError(f"{name} must be a number in (0, 1], got {value!r}")
    return float(value)
