"""``grounded-sam``: Grounding DINO's best box for the query, segmented by SAM (Ren et al., 2024).

Grounding DINO scores each of its queries against every text token; a box's score is its best token's
probability, kept above ``box_threshold`` (``text_threshold`` only picks the words that label a box). The
highest-scoring box goes to SAM; with none above the threshold the mask is empty, which the benchmark
scores as a miss. Boxes come out as (cx, cy, w, h) fractions of each image's own (unpadded) size, so the
processor's post-processing with each image's (H, W) gives pixels in the original image.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

from grounding.zoo.hf import check_threshold, load_pretrained, require_transformers, resolve_device
from grounding.zoo.sam import BoxPromptedGrounder, Detections, SamBoxSegmenter

NAME = "grounded-sam"


def caption(query: str) -> str:
    """The query as Grounding DINO was trained on captions: lower case, ending with "."."""
    text = query.strip().lower()
    return text if text.endswith(".") else text + "."


class GroundedSAM(BoxPromptedGrounder):
    """Grounding DINO -> SAM.

    Args:
        detector: Grounding DINO checkpoint, a hub id or a ``save_pretrained`` folder (model and processor).
        segmenter: SAM checkpoint, likewise.
        box_threshold: keep boxes whose score exceeds this, in (0, 1] (the GroundedSAM demo's 0.35).
        text_threshold: a token labels a box above this, in (0, 1] (the demo's 0.25).
        device: "auto", "cpu", "cuda" or "cuda:N".

    Raises:
        ValueError: a threshold or the device is invalid.
        WeightsUnavailableError: a checkpoint is neither a folder nor cached, and cannot be downloaded.
    """

    def __init__(
        self,
        detector: str = "IDEA-Research/grounding-dino-tiny",
        segmenter: str = "facebook/sam-vit-base",
        box_threshold: float = 0.35,
        text_threshold: float = 0.25,
        device: str = "auto",
    ) -> None:
        self.box_threshold = check_threshold(box_threshold, "box_threshold")
        self.text_threshold = check_threshold(text_threshold, "text_threshold")
        transformers = require_transformers()
        self.device = resolve_device(device)
        self.processor = load_pretrained(transformers.AutoProcessor.from_pretrained, detector, NAME, "detector")
        model = load_pretrained(
            transformers.AutoModelForZeroShotObjectDetection.from_pretrained, detector, NAME, "detector"
        )
        self.model = model.to(self.device).eval()
        super().__init__(SamBoxSegmenter(segmenter, self.device, grounder=NAME))

    def detect(self, rgbs: Sequence[np.ndarray], queries: Sequence[str]) -> list[Detections]:
        # Every caption ends with ".", so the processor takes the list as one caption per image; a list of
        # strings without "." it would merge into a single caption of candidate labels.
        inputs = self.processor(
            images=list(rgbs),
            text=[caption(query) for query in queries],
            padding=True,  # captions of different lengths; the model masks the padding tokens out
            truncation=True,
            max_length=self.model.config.max_text_len,  # longer text has no slot in the token logits
            return_tensors="pt",
        ).to(self.device)
        with torch.inference_mode():
            outputs = self.model(**inputs)
        sizes = [rgb.shape[:2] for rgb in rgbs]
        results = self.processor.post_process_grounded_object_detection(
            outputs,
            inputs["input_ids"],
            threshold=self.box_threshold,
            text_threshold=self.text_threshold,
            target_sizes=sizes,
        )
        return [
            Detections.from_pixel_boxes(r["boxes"].float().cpu().numpy(), r["scores"].float().cpu().numpy(), h, w)
            for r, (h, w) in zip(results, sizes, strict=True)
        ]
