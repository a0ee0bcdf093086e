"""SAM prompted with one box per image, and the two-stage "detector box -> SAM mask" grounder built on it.

``GroundedSAM`` and ``OWLv2SAM`` differ only in their detector: each implements
``BoxPromptedGrounder.detect`` (pixel boxes in the original image, best first) and shares the rest, the
input checks, keeping the last detections and the batched SAM stage, from here.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch

from grounding.base import Camera, Grounder, check_batch, check_query, check_rgb
from grounding.zoo.hf import load_pretrained, require_transformers, resolve_device


@dataclass(frozen=True)
class Detections:
    """One image's detections above the detector's threshold, best first."""

    boxes: np.ndarray  # (N, 4) float pixel corners (x0, y0, x1, y1) in the original image
    scores: np.ndarray  # (N,) the detector's scores, descending

    @classmethod
    def from_pixel_boxes(cls, boxes: np.ndarray, scores: np.ndarray, height: int, width: int) -> Detections:
        """Boxes clipped to the (height, width) image and sorted by score; boxes left with no area are dropped:
        a box wholly outside the image (OWLv2 can box its padding) holds nothing to segment."""
        boxes = np.clip(np.asarray(boxes, dtype=np.float64).reshape(-1, 4), 0.0, [width, height, width, height])
        scores = np.asarray(scores, dtype=np.float64).reshape(-1)
        if len(boxes) != len(scores):
            raise ValueError(f"got {len(boxes)} boxes but {len(scores)} scores")
        keep = (boxes[:, 2] > boxes[:, 0]) & (boxes[:, 3] > boxes[:, 1])
        order = np.argsort(-scores[keep], kind="stable")
        return cls(boxes[keep][order], scores[keep][order])

    @property
    def best(self) -> np.ndarray | None:
        """The highest-scoring box, or None when nothing passed the threshold."""
        return self.boxes[0] if len(self.boxes) else None


class SamBoxSegmenter:
    """Segment Anything prompted with one pixel box per image (``transformers`` ``SamModel``).

    Args:
        checkpoint: a hub id or a folder written by ``save_pretrained`` (model and processor).
        device: "auto", "cpu", "cuda" or "cuda:N".
        grounder: the registered name of the grounder that owns it, for the missing-weights message.

    Raises:
        WeightsUnavailableError: the checkpoint is neither a folder nor cached, and cannot be downloaded.
    """

    def __init__(self, checkpoint: str = "facebook/sam-vit-base", device: str = "auto", grounder: str = "sam") -> None:
        transformers = require_transformers()
        self.device = resolve_device(device)
        self.processor = load_pretrained(transformers.SamProcessor.from_pretrained, checkpoint, grounder, "segmenter")
        model = load_pretrained(transformers.SamModel.from_pretrained, checkpoint, grounder, "segmenter")
        self.model = model.to(self.device).eval()

    def segment(self, rgbs: Sequence[np.ndarray], boxes: Sequence[np.ndarray | None]) -> list[np.ndarray]:
        """One (H, W) bool mask per image: SAM's mask for its box, or an empty mask where the box is None.

        All images with a box go through SAM in one forward pass; their masks are scaled back to each
        image's own (H, W), so a batch may mix image sizes.

        Raises:
            ValueError: the lengths differ, or a box is not four finite numbers.
        """
        if len(rgbs) != len(boxes):
            raise ValueError(f"segment needs one box (or None) per image: {len(rgbs)} images, {len(boxes)} boxes")
        masks = [np.zeros(np.shape(rgb)[:2], dtype=bool) for rgb in rgbs]
        prompted = [i for i, box in enumerate(boxes) if box is not None]
        if not prompted:
            return masks
        prompts = []
        for i in prompted:
            box = np.asarray(boxes[i], dtype=np.float64)
            if box.shape != (4,) or not np.isfinite(box).all():
                raise ValueError(f"boxes[{i}] must be four finite pixel coordinates (x0, y0, x1, y1), got {boxes[i]!r}")
            prompts.append([box.tolist()])  # SAM's layout: per image, a list of boxes
        inputs = self.processor(images=[rgbs[i] for i in prompted], input_boxes=prompts, return_tensors="pt")
        dtype = self.model.dtype
        with torch.inference_mode():
            # multimask_output=False, as in SAM's own box-prompt example and the GroundedSAM demo: the three
            # masks resolve a single click's ambiguity (a part or the whole?), which a box does not have, so
            # SAM's single-mask output token answers without trusting the IoU head to pick among the three.
            outputs = self.model(
                pixel_values=inputs["pixel_values"].to(self.device, dtype),
                input_boxes=inputs["input_boxes"].to(self.device, dtype),
                multimask_output=False,
            )
        # Low-res logits -> the padded square SAM saw -> crop the padding -> each image's original size.
        found = self.processor.post_process_masks(
            outputs.pred_masks.float().cpu(), inputs["original_sizes"], inputs["reshaped_input_sizes"]
        )
        for i, mask in zip(prompted, found, strict=True):
            masks[i] = mask[0, 0].numpy().astype(bool)
        return masks


class BoxPromptedGrounder(Grounder):
    """A detector's best box for the query, segmented by SAM; subclasses implement ``detect``.

    ``last_boxes`` holds the last batch's ``Detections`` (one per image, all boxes above the threshold), for
    debugging: an empty mask means its ``Detections`` is empty, i.e. the detector found nothing.
    """

    def __init__(self, segmenter: SamBoxSegmenter) -> None:
        self.segmenter = segmenter
        self.last_boxes: list[Detections] = []

    def detect(self, rgbs: Sequence[np.ndarray], queries: Sequence[str]) -> list[Detections]:
        """The detections for each (image, query) pair, in one detector forward pass."""
        raise NotImplementedError

    def predict_batch(
        self,
        rgbs: Sequence[np.ndarray],
        queries: Sequence[str],
        depths: Sequence[np.ndarray | None] | None = None,
        cameras: Sequence[Camera | None] | None = None,
    ) -> list[np.ndarray]:
        check_batch(rgbs, queries, depths, cameras)  # depth and camera are not used: RGB detectors
        rgbs = [check_rgb(rgb, f"rgbs[{i}]") for i, rgb in enumerate(rgbs)]
        queries = [check_query(query, f"queries[{i}]") for i, query in enumerate(queries)]
        if not rgbs:
            self.last_boxes = []
            return []
        self.last_boxes = self.detect(rgbs, queries)
        return self.segmenter.segment(rgbs, [detections.best for detections in self.last_boxes])

    def propose(
        self,
        rgb: np.ndarray,
        depth: np.ndarray | None = None,
        camera: Camera | None = None,
        k: int | None = None,
        query: str | None = None,
    ) -> list[np.ndarray]:
        """The masks of the detector's ``k`` best boxes for ``query``, best first: the proposal source of
        the paper's hybrid rule (``hybrid:grounded-sam+hifics-sim``)."""
        rgb = check_rgb(rgb)
        query = check_query(query)
        [detections] = self.detect([rgb], [query])
        boxes = list(detections.boxes[: len(detections.boxes) if k is None else k])
        return self.segmenter.segment([rgb] * len(boxes), boxes) if boxes else []
