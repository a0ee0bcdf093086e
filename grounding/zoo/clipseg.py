"""CLIPSeg (Lüddecke & Ecker, CVPR 2022) as a grounder: a frozen CLIP with a light decoder that turns an
image and a text prompt into a per-pixel logit map (352 x 352 for the released checkpoints).

The mask is ``sigmoid(logits)`` resized bilinearly to the image's (H, W), then ``> threshold``; with
``single_region=True`` only the connected region with the most probability mass is kept
(``grounding.regions.most_probable_region``, as ``hifics-sim`` does).

Threshold: ``THRESHOLD = 0.3`` is the authors' own binarisation for referring expressions: their PhraseCut
table (the paper's referring-expression benchmark) reports CLIPSeg's mIoU and foreground IoU at a fixed
t = 0.3 (``Tables.ipynb`` and the ``pc_miou_0.3`` / ``pc_fgiou_0.3`` columns of ``experiments/phrasecut.yaml``
in github.com/timojl/clipseg); their quick-start only shows the sigmoid map. It is not tuned on this
benchmark, which needs the weights. With them, choose it on val, never on test. The project's threshold
sweep (``benchmarks/diagnostics/threshold_sweep.py``) takes HiFi-CS grounders only (it calls their
``predict_proba_batch`` and refuses any other class), so run ``eval-grounder`` once per threshold instead
and keep the best val mIoU::

    hifics-sim export-dataset --out data/clipseg_val
    for T in 0.1 0.2 0.3 0.4 0.5; do
        hifics-sim eval-grounder --grounder clipseg --arg threshold=$T --data data/clipseg_val --split val \\
            --out runs/clipseg_val_t$T.json
    done

(add ``--arg single_region=true`` to sweep the one-region masks). ``predict_proba_batch`` gives the
probabilities for a sweep of one's own in a single pass.
"""

from __future__ import annotations

from collections.abc import Sequence
from numbers import Real

import numpy as np
import torch
import torch.nn.functional as F

from grounding.base import check_batch, check_query, check_rgb
from grounding.regions import ProbabilityMapGrounder
from grounding.zoo.hf import load_pretrained, require_transformers, resolve_device

NAME = "clipseg"
DEFAULT_CHECKPOINT = "CIDAS/clipseg-rd64-refined"
THRESHOLD = 0.3


class CLIPSeg(ProbabilityMapGrounder):
    """A CLIPSeg checkpoint (hub id or ``save_pretrained`` folder) as a grounder.

    Args:
        checkpoint: holds both ``CLIPSegForImageSegmentation`` and ``CLIPSegProcessor``.
        threshold: probability above which a pixel is on the object, in (0, 1).
        device: "auto" (CUDA when visible), "cpu", "cuda" or "cuda:N".
        single_region: keep only the most probable connected region of the thresholded mask.

    Raises:
        ValueError: a bad ``threshold``, ``single_region`` or ``device``.
        WeightsUnavailableError: the checkpoint is neither a folder nor in the Hugging Face cache.
    """

    def __init__(
        self,
        checkpoint: str = DEFAULT_CHECKPOINT,
        threshold: float = THRESHOLD,
        device: str = "auto",
        single_region: bool = False,
    ):
        if isinstance(threshold, bool) or not isinstance(threshold, Real) or not 0.0 < threshold < 1.0:
            raise ValueError(f"grounder {NAME!r}: threshold must be a number in (0, 1), got {threshold!r}")
        if not isinstance(single_region, bool):
            raise ValueError(f"grounder {NAME!r}: single_region must be True or False, got {single_region!r}")
        transformers = require_transformers()
        self.device = resolve_device(device)
        self.threshold = float(threshold)
        self.single_region = single_region
        model = load_pretrained(transformers.CLIPSegForImageSegmentation.from_pretrained, checkpoint, NAME)
        self.model = model.to(self.device).eval()
        self.processor = load_pretrained(transformers.CLIPSegProcessor.from_pretrained, checkpoint, NAME)
        # The position-embedding table, not the tokenizer's model_max_length, bounds the prompt.
        self.max_tokens = self.model.config.text_config.max_position_embeddings

    def predict_proba_batch(self, rgbs: Sequence[np.ndarray], queries: Sequence[str]) -> list[np.ndarray]:
        """Per-pixel probabilities (H, W) float32 of each image showing its query's object, one forward pass."""
        check_batch(rgbs, queries, None, None)
        rgbs = [check_rgb(rgb, f"rgbs[{i}]") for i, rgb in enumerate(rgbs)]
        queries = [check_query(query, f"queries[{i}]") for i, query in enumerate(queries)]
        if not rgbs:
            return []
        inputs = self.processor(
            text=queries, images=rgbs, padding=True, truncation=True, max_length=self.max_tokens, return_tensors="pt"
        ).to(self.device)
        with torch.inference_mode():
            probabilities = torch.sigmoid(self.model(**inputs).logits.float())
            # Probabilities, not logits, are interpolated: every upsampled value is then a mix of the model's own
            # probabilities, so the threshold means the same at the model's resolution and at the image's.
            resized = [
                F.interpolate(p[None, None], size=rgb.shape[:2], mode="bilinear", align_corners=False)[0, 0]
                for p, rgb in zip(probabilities, rgbs, strict=True)
            ]
        return [p.cpu().numpy() for p in resized]
