"""open_clip glue shared by HiFi-CS and ``clip-zeroshot``: custom configs, model creation, torch threads.

``register_open_clip_config`` makes a config dict known to open_clip by name, ``create_clip`` builds an
open_clip model with messages that say what is missing (an architecture, a tag, the network),
``weights_loaded_next`` silences open_clip's random-init warning where weights are loaded right after,
and ``set_torch_threads`` caps torch's intra-op threads at the CPUs this process may use.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import logging
import os
import tempfile
from pathlib import Path

import open_clip
import torch
from torch import nn


def register_open_clip_config(arch: str, model_cfg: dict) -> None:
    """Make ``model_cfg`` known to open_clip as ``arch`` (via ``open_clip.add_model_config``).

    A no-op when ``arch`` already has this config; a ValueError when it has another one.
    """
    if not isinstance(model_cfg, dict) or not {"embed_dim", "vision_cfg", "text_cfg"} <= set(model_cfg):
        raise ValueError("model_cfg must be an open_clip config dict with embed_dim, vision_cfg and text_cfg")
    model_cfg = json.loads(json.dumps(model_cfg))  # JSON-native (lists, not tuples), as open_clip reads it back
    existing = open_clip.get_model_config(arch)
    if existing is not None:
        if existing != model_cfg:
            raise ValueError(f"open_clip already has a different config named {arch!r}; choose another arch name")
        return
    text = json.dumps(model_cfg, sort_keys=True)
    folder = Path(tempfile.gettempdir()) / "hifics_sim_open_clip" / hashlib.sha1(text.encode()).hexdigest()[:16]
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{arch}.json"
    temporary = folder / f".{arch}.{os.getpid()}.tmp"
    temporary.write_text(text)
    os.replace(temporary, path)
    open_clip.add_model_config(path)


class _DropRandomInitNotice(logging.Filter):
    def filter(self, record: logging.LogRecord) -> bool:
        return "No pretrained weights loaded" not in record.getMessage()


@contextlib.contextmanager
def weights_loaded_next():
    """Silence open_clip's "initialized randomly" warning where a state dict is loaded right after."""
    logger, notice = logging.getLogger("open_clip.factory"), _DropRandomInitNotice()
    logger.addFilter(notice)
    try:
        yield
    finally:
        logger.removeFilter(notice)


def create_clip(arch: str, pretrained: str | None, input_size: int, quick_gelu: bool, device: str) -> nn.Module:
    if open_clip.get_model_config(arch) is None:
        raise ValueError(
            f"open_clip has no architecture {arch!r}; pick one of open_clip.list_models(), or pass "
            "model_cfg={...} (or register a config file with open_clip.add_model_config)"
        )
    tags = open_clip.list_pretrained_tags_by_model(arch)
    if pretrained is not None and pretrained not in tags and not Path(pretrained).is_file():
        raise ValueError(
            f"pretrained={pretrained!r} for arch {arch!r} is neither an open_clip tag (known: {tags}) "
            "nor an existing checkpoint file"
        )
    try:
        return open_clip.create_model(
            arch, pretrained=pretrained, force_image_size=input_size, force_quick_gelu=quick_gelu, device=device
        )
    except (RuntimeError, OSError) as error:
        raise RuntimeError(
            f"could not load the open_clip weights for arch {arch!r}, pretrained tag {pretrained!r}: {error}\n"
            "Offline? Fetch the checkpoint on a machine with network access (open_clip keeps it in the Hugging "
            "Face cache, e.g. open_clip_pytorch_model.bin or open_clip_model.safetensors) and pass its local "
            "path instead of the tag: pretrained='/path/to/checkpoint' (train-grounder --pretrained PATH)."
        ) from error


def set_torch_threads(num_threads: int | None) -> None:
    if num_threads is not None:
        if num_threads < 1:
            raise ValueError(f"num_threads must be >= 1 or None, got {num_threads}")
        torch.set_num_threads(num_threads)
        return
    # torch sizes its pool from the host's cores; in a container or under taskset that oversubscribes the
    # CPUs we may actually use, which slows every op. Cap at the usable count; never raise it.
    usable = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
    if torch.get_num_threads() > usable:
        torch.set_num_threads(usable)
