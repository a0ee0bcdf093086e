"""``hifics`` and ``hifics-sim``: a HiFi-CS model (``hifics_model.py``) as a grounder.

``HiFiCSGrounder`` resizes each image to the model input, thresholds the model's per-pixel probability and
brings the mask back to the image's size; ``HiFiCSGrounder.from_checkpoint`` (the registry's ``hifics``)
loads a checkpoint of the user's own, ``load_sim_grounder`` (``hifics-sim``) the committed one.

The model, its config and the open_clip glue live in ``hifics_model.py``, ``hifics_config.py`` and
``open_clip_glue.py``; their public names are importable from here too (``from grounding.hifics import
HiFiCS, HiFiCSConfig``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from grounding.base import check_batch
from grounding.hifics_config import HiFiCSConfig
from grounding.hifics_model import HiFiCS
from grounding.open_clip_glue import register_open_clip_config, set_torch_threads, weights_loaded_next
from grounding.regions import ProbabilityMapGrounder

__all__ = [
    "DEFAULT_CHECKPOINT",
    "SIM_THRESHOLD",
    "HiFiCS",
    "HiFiCSConfig",
    "HiFiCSGrounder",
    "load_sim_grounder",
    "probabilities_at_image_size",
    "register_open_clip_config",
    "weights_loaded_next",
]


class HiFiCSGrounder(ProbabilityMapGrounder):
    """Grounder around a HiFiCS model: resize to the model input, CLIP-normalise, threshold the
    probability at ``threshold``, and bring the mask back to each image's (H, W).

    ``single_region`` keeps only the connected region above ``threshold`` with the most probability
    mass (``grounding.regions.most_probable_region``): a referring query names one object, so stray
    blobs on look-alikes are dropped. Off by default, which is the paper's plain thresholded mask.

    A call with the images of the call before and other queries (a query ladder's next round) reuses
    that call's image-tower activations (``_encoded_images``): the same masks, a round without the ViT.

    ``num_threads`` sets torch's intra-op threads (process-wide); None keeps torch's choice, capped at
    the CPUs this process may use. On a CPU shared with other busy processes, 1 is often fastest for
    small models (thread hand-offs stall when a sibling thread is descheduled).
    """

    def __init__(
        self, model: HiFiCS, threshold: float = 0.5, num_threads: int | None = None, single_region: bool = False
    ):
        if not isinstance(model, HiFiCS):
            raise ValueError(f"model must be a HiFiCS, got {type(model).__name__}")
        if not 0.0 < threshold < 1.0:
            raise ValueError(f"threshold must be in (0, 1), got {threshold}")
        if not isinstance(single_region, bool):
            raise ValueError(f"single_region must be True or False, got {single_region!r}")
        set_torch_threads(num_threads)
        self.model = model.eval()
        self.threshold = threshold
        self.single_region = single_region
        self._last_images: _EncodedImages | None = None

    @classmethod
    def from_checkpoint(
        cls,
        checkpoint: str | Path | None = None,
        pretrained: str | None = None,
        threshold: float = 0.5,
        device: str = "cpu",
        num_threads: int | None = None,
        single_region: bool = False,
    ) -> HiFiCSGrounder:
        """The registry's ``hifics``: a model saved by ``HiFiCS.save`` / ``train-grounder``."""
        if checkpoint is None:
            raise ValueError(
                "the hifics grounder needs checkpoint=PATH to a .safetensors file written by "
                "'hifics-sim train-grounder' or HiFiCS.save"
            )
        model = HiFiCS.load(checkpoint, pretrained=pretrained, device=_device(device))
        return cls(model, threshold, num_threads, single_region)

    def predict_proba_batch(self, rgbs: Sequence[np.ndarray], queries: Sequence[str]) -> list[np.ndarray]:
        """Per-pixel probabilities (H, W) float32 of each image belonging to its query's object."""
        check_batch(rgbs, queries, None, None)
        if not rgbs:
            return []
        with torch.inference_mode():
            images, activations = self._encoded_images(rgbs, queries)
            logits = self.model.decode_texts(activations, images, queries)
            return probabilities_at_image_size(logits, [rgb.shape[:2] for rgb in rgbs])

    def _encoded_images(self, rgbs: Sequence[np.ndarray], queries: Sequence[str]) -> tuple[torch.Tensor, torch.Tensor]:
        """The model input and image-tower activations of ``rgbs``: the last call's when it had the same
        images with other queries (a query ladder's next round: the same views, a richer query; the frozen
        tower gives the same activations, so the masks are the same), else computed now. A call identical
        to the last is computed again, so that a determinism check (hifics-bench's) still runs the whole model.
        """
        last = self._last_images
        if (
            last is not None
            and last.queries != list(queries)
            and len(last.rgbs) == len(rgbs)
            and all(np.array_equal(a, b) for a, b in zip(last.rgbs, rgbs, strict=True))
        ):
            return last.images, last.activations
        images = self.model.preprocess(rgbs)
        activations = self.model.encode_image(images)
        self._last_images = _EncodedImages([np.array(rgb) for rgb in rgbs], list(queries), images, activations)
        return images, activations


@dataclass(frozen=True)
class _EncodedImages:
    """One ``predict_proba_batch`` call's images (copies), queries, model input and image-tower activations."""

    rgbs: list[np.ndarray]
    queries: list[str]
    images: torch.Tensor
    activations: torch.Tensor


def probabilities_at_image_size(logits: torch.Tensor, sizes: Sequence[tuple[int, int]]) -> list[np.ndarray]:
    """Per-pixel probabilities (H, W) float32 from model logits (B, 1, S, S), each resized to its (H, W)."""
    probabilities = []
    for size, logit in zip(sizes, logits, strict=True):
        logit = F.interpolate(logit[None], size=tuple(size), mode="bilinear", align_corners=False)
        probabilities.append(torch.sigmoid(logit)[0, 0].cpu().numpy())
    return probabilities


DEFAULT_CHECKPOINT = Path(__file__).resolve().parent / "checkpoints" / "hifics-sim.safetensors"


# Chosen on val, never on test, for the single-region masks hifics-sim returns. The shipped model on every third
# five-view val level-3 query (1,429 queries; python -m benchmarks.diagnostics.threshold_sweep --data
# data/hifics_v5 --split val --level 3 --every 3), mIoU / P@50 / P@90: 69.2 / 74.4 / 57.2 at 0.05,
# 69.1 / 74.0 / 57.5 at 0.1, 68.6 / 73.5 / 56.5 at 0.2, 67.5 / 72.3 / 53.3 at 0.4: flat below 0.2, and 0.1
# keeps the best P@90.
SIM_THRESHOLD = 0.1


def _device(device: str) -> str:
    """``device`` with "auto" resolved: cuda when torch sees a GPU, else cpu."""
    if device == "auto":
        return "cuda" if torch.cuda.is_available() else "cpu"
    return device


def load_sim_grounder(
    checkpoint: str | Path | None = None,
    threshold: float = SIM_THRESHOLD,
    num_threads: int | None = None,
    single_region: bool = True,
    device: str = "cpu",
) -> HiFiCSGrounder:
    """The registry's ``hifics-sim``: the committed offline checkpoint (sim-pretrained CLIP + decoder).

    No network: the backbone's weights are inside the file. It returns the single most probable region
    (``single_region=False`` gives the plain thresholded mask). ``grounding/checkpoints/README.md`` says
    how it was trained and how to reproduce it.
    """
    path = Path(checkpoint) if checkpoint is not None else DEFAULT_CHECKPOINT
    if checkpoint is None and not path.is_file():  # a path of the user's own gets HiFiCS.load's message
        raise FileNotFoundError(
            f"no HiFi-CS checkpoint at {path}; build one with the commands in grounding/checkpoints/README.md "
            "(hifics-sim export-dataset, pretrain-clip, train-grounder --include-backbone --half)"
        )
    return HiFiCSGrounder(HiFiCS.load(path, device=_device(device)), threshold, num_threads, single_region)
