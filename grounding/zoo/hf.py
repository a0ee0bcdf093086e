"""What every ``transformers`` grounder shares: the import, the device, loading weights with one clear
error when they cannot be had, and boxes in pixels."""

from __future__ import annotations

import functools
import os
from collections.abc import Callable
from typing import Any

import numpy as np

DEVICES = ("auto", "cpu", "cuda")
ZOO_EXTRA = "pip install -e '.[zoo]'"


class WeightsUnavailableError(ValueError):
    """A checkpoint path that is no model folder, or a hub id neither cached nor downloadable here."""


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
    """``loader(folder)`` (a ``from_pretrained``) on the checkpoint's folder, with a missing-weights failure
    said in one line.

    A checkpoint that looks like a path is a folder or an error saying what is wrong with the path. A hub
    id is looked up in the Hugging Face cache first and loaded from its snapshot folder without any
    request; only an id that is not cached goes to the hub, after one request has found the hub
    reachable: ``from_pretrained`` retries an unreachable hub for ~30 s before it gives up.

    Args:
        loader: e.g. ``SamModel.from_pretrained``; it is given a folder, or the hub id to download.
        checkpoint: a hub id or a local folder written by ``save_pretrained``.
        grounder: the grounder's registered name, for the message.
        what: the argument that names the checkpoint (``checkpoint``, ``detector``, ``segmenter``).

    Raises:
        WeightsUnavailableError: the path is not a folder, the folder holds no model, or the weights are
            neither in the cache nor downloadable here; the message says which and how to get them.
    """
    if not isinstance(checkpoint, str) or not checkpoint:
        raise ValueError(f"grounder {grounder!r}: {what} must be a hub id or a folder, got {checkpoint!r}")
    folder = os.path.expanduser(checkpoint)
    if os.path.isdir(folder):
        return _load_folder(loader, folder, f"grounder {grounder!r}: {what} folder {checkpoint!r}")
    if looks_local(checkpoint):
        problem = "is a file, not a folder" if os.path.exists(folder) else "does not exist"
        raise WeightsUnavailableError(
            f"grounder {grounder!r}: {what} {checkpoint!r} {problem}; give a folder written by save_pretrained "
            "(model and processor) or a hub id"
        )
    snapshot = cached_snapshot(checkpoint)
    if snapshot is not None:
        try:
            return loader(snapshot)
        except OSError:  # a partial snapshot (one file downloaded): the hub may have the rest
            why = hub_unreachable()
            if why:
                raise WeightsUnavailableError(
                    f"grounder {grounder!r}: {what} {checkpoint!r} is only partly in the Hugging Face cache "
                    f"({snapshot}) and the hub cannot be reached here ({why}); on a machine with network run "
                    f"`hf download {checkpoint}` and copy the cache"
                ) from None
    elif why := hub_unreachable():
        raise WeightsUnavailableError(_not_cached(checkpoint, grounder, what, why))
    try:
        return loader(checkpoint)
    except OSError as error:  # transformers raises OSError (or a subclass) for every "cannot find the files"
        raise WeightsUnavailableError(_not_cached(checkpoint, grounder, what, _one_line(error))) from None


def looks_local(checkpoint: str) -> bool:
    """Whether ``checkpoint`` is meant as a path, not a hub id: absolute, ``./``, ``../`` or ``~``, or on disk."""
    return (
        os.path.isabs(checkpoint)
        or checkpoint.startswith(("./", "../", "~", ".\\", "..\\"))
        or os.path.exists(checkpoint)
    )


def cached_snapshot(checkpoint: str) -> str | None:
    """The folder of ``checkpoint``'s snapshot in the Hugging Face cache (its ``main`` revision), or None
    when it is not cached, is not a hub id, or ``huggingface_hub`` is missing; no network is used."""
    try:
        from huggingface_hub import snapshot_download
    except ImportError:
        return None
    try:
        return snapshot_download(checkpoint, local_files_only=True)
    except (OSError, ValueError):  # LocalEntryNotFoundError (incomplete too), HFValidationError (not an id)
        return None


# A probe waits this long for the hub's answer: long enough for a slow link, short next to the ~30 s
# that from_pretrained's retries spend on a hub that does not answer.
HUB_PROBE_TIMEOUT_S = 5.0


def hub_unreachable() -> str:
    """Why the Hugging Face hub cannot be reached from here (``HF_HUB_OFFLINE``, or one HEAD request's
    error, with no retries), or "" when it answers. One probe per endpoint per process: a run loads
    several checkpoints, and the network does not come and go between them."""
    try:
        from huggingface_hub import constants
    except ImportError:
        return "huggingface_hub is not installed"
    if constants.HF_HUB_OFFLINE:
        return "HF_HUB_OFFLINE is set"
    return _probe(constants.ENDPOINT)


@functools.cache
def _probe(endpoint: str) -> str:
    from huggingface_hub import get_session

    try:
        get_session().head(endpoint, timeout=HUB_PROBE_TIMEOUT_S)
    except Exception as error:  # any transport failure (DNS, refused, timeout, proxy) means "not from here"
        return f"{endpoint}: {_one_line(error, 120) or type(error).__name__}"
    return ""


def _load_folder(loader: Callable[..., Any], folder: str, named: str) -> Any:
    try:
        return loader(folder)
    except OSError as error:
        raise WeightsUnavailableError(
            f"{named} holds no loadable model (save it with save_pretrained): {_one_line(error)}"
        ) from None


def _not_cached(checkpoint: str, grounder: str, what: str, why: str) -> str:
    return (
        f"grounder {grounder!r}: {what} {checkpoint!r} is not in the Hugging Face cache ({_cache_dir()}) and "
        f"cannot be downloaded here ({why}); on a machine with network run `hf download {checkpoint}` and copy "
        f"the cache (or set HF_HOME), or pass a folder written by save_pretrained: "
        f"--grounder-arg {grounder}:{what}=/path/to/folder"
    )


def _one_line(error: BaseException, limit: int = 200) -> str:
    return " ".join(str(error).split())[:limit]


def _cache_dir() -> str:
    try:
        from huggingface_hub.constants import HF_HUB_CACHE

        return str(HF_HUB_CACHE)
    except ImportError:
        return os.environ.get("HF_HOME", "~/.cache/huggingface")


def is_cached(checkpoint: str) -> bool:
    """Whether ``checkpoint`` is a local folder or has a snapshot in the Hugging Face cache (no network)."""
    return os.path.isdir(os.path.expanduser(checkpoint)) or cached_snapshot(checkpoint) is not None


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
