"""``owlv2-sam``: OWLv2's best box for the query, segmented by SAM.

OWLv2 scores every image patch's box against the query text (one query per image here). Its processor
pads each image at the bottom and right to a square of side max(H, W) before resizing, so the model's
(cx, cy, w, h) boxes are fractions of that padded square, not of the image: scaling them by (W, H)
would stretch every box of a landscape image vertically. They are scaled by the square's side instead,
then clipped to the image; a box wholly inside the padding is dropped.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

from grounding.zoo.hf import check_threshold, load_pretrained, require_transformers, resolve_device
from grounding.zoo.sam import BoxPromptedGrounder, Detections, SamBoxSegmenter

NAME = "owlv2-sam"


class OWLv2SAM(BoxPromptedGrounder):
    """OWLv2 -> SAM.

    Args:
        detector: OWLv2 checkpoint, a hub id or a ``save_pretrained`` folder (model and processor).
        segmenter: SAM checkpoint, likewise.
        box_threshold: keep boxes whose score exceeds this, in (0, 1].
        device: "auto", "cpu", "cuda" or "cuda:N".

    Raises:
        ValueError: the threshold or the device is invalid.
        WeightsUnavailableError: a checkpoint is neither a folder nor cached, and cannot be downloaded.
    """

    def __init__(
        self,
        detector: str = "google/owlv2-base-patch16-ensemble",
        segmenter: str = "facebook/sam-vit-base",
        # 0.1, transformers' default for OWLv2 post-processing, well below Grounding DINO's 0.35: OWLv2's
        # sigmoid scores run low for free-form text, and as only the best box is used the threshold just
        # decides when to answer "nothing here", which the benchmark always scores as a miss.
        box_threshold: float = 0.1,
        device: str = "auto",
    ) -> None:
        self.box_threshold = check_threshold(box_threshold, "box_threshold")
        transformers = require_transformers()
        self.device = resolve_device(device)
        self.processor = load_pretrained(transformers.Owlv2Processor.from_pretrained, detector, NAME, "detector")
        model = load_pretrained(transformers.Owlv2ForObjectDetection.from_pretrained, detector, NAME, "detector")
        self.model = model.to(self.device).eval()
        super().__init__(SamBoxSegmenter(segmenter, self.device, grounder=NAME))

    def detect(self, rgbs: Sequence[np.ndarray], queries: Sequence[str]) -> list[Detections]:
        inputs = self.processor(
            images=list(rgbs),
            text=[[query] for query in queries],  # one text query per image
            truncation=True,  # the text tower has a fixed number of positions (16 in the released models)
            max_length=self.model.config.text_config.max_position_embeddings,
            return_tensors="pt",
        ).to(self.device)
        with torch.inference_mode():
            outputs = self.model(**inputs)
        # The padded square as the target size: the installed transformers scales boxes by max(H, W) of the
        # size it is given, earlier releases by that size itself (their docs passed the padded image's), so
        # a square is right under both; the boxes are then clipped to the image in Detections.
        squares = [(max(rgb.shape[:2]),) * 2 for rgb in rgbs]
        results = self.processor.post_process_grounded_object_detection(
            outputs=outputs, threshold=self.box_threshold, target_sizes=squares
        )
        return [
            Detections.from_pixel_boxes(
                r["boxes"].float().cpu().numpy(), r["scores"].float().cpu().numpy(), *rgb.shape[:2]
            )
            for r, rgb in zip(results, rgbs, strict=True)
        ]
