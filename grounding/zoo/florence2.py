"""Florence-2 (Xiao et al., CVPR 2024) as a grounder, through its referring-expression segmentation task.

The model reads ``<REFERRING_EXPRESSION_SEGMENTATION>`` + the query and generates polygons as location
tokens (``<loc_0>`` .. ``<loc_999>``, bins of the image's width and height); the processor's
``post_process_generation`` turns them into pixel coordinates and ``polygons_to_mask`` fills them.
Florence-2 gives no scores, so there is no threshold; no polygon gives an empty mask.

Weights: transformers' own ``Florence2ForConditionalGeneration`` reads the converted checkpoints
(``florence-community/Florence-2-base``, ``florence-community/Florence-2-large``). The original
``microsoft/Florence-2-*`` repositories hold the remote-code format (text model ``florence2_language``),
which it cannot read; this grounder says so rather than run remote code.

Pixel convention (``polygons_to_mask``): a vertex (x, y) is in continuous pixel coordinates, pixel (u, v)
covering [u, u + 1) x [v, v + 1), as in ``grounding.zoo.hf``'s boxes. A pixel is on the mask when its
centre (u + 0.5, v + 0.5) lies inside a polygon (even-odd rule); a centre exactly on an edge is inside
on the edge where a scanline enters the polygon and outside where it leaves, so the rectangle with
corners (x0, y0) and (x1, y1) at integer coordinates sets exactly the pixels x0 <= u < x1, y0 <= v < y1.
Several polygons are united.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

from grounding.base import Camera, Grounder, check_batch, check_query, check_rgb
from grounding.zoo.hf import load_pretrained, require_transformers, resolve_device

NAME = "florence2"
DEFAULT_CHECKPOINT = "florence-community/Florence-2-base"
TASK = "<REFERRING_EXPRESSION_SEGMENTATION>"


def polygons_to_mask(polygons: Sequence[Sequence[float] | np.ndarray], height: int, width: int) -> np.ndarray:
    """The (height, width) bool mask of the pixels whose centres lie inside any of ``polygons``.

    Args:
        polygons: each a flat [x0, y0, x1, y1, ...] or an (N, 2) array of vertices in pixel coordinates
            (the module docstring gives the convention); fewer than 3 vertices cover no pixel. Vertices
            outside the image are allowed: the polygon is clipped.
        height: rows of the mask.
        width: columns of the mask.

    Raises:
        ValueError: a size is not a positive integer, or a polygon has an odd number of coordinates or a
            non-finite one.
    """
    for name, size in (("height", height), ("width", width)):
        if isinstance(size, bool) or not isinstance(size, (int, np.integer)) or size < 1:
            raise ValueError(f"{name} must be a positive integer, got {size!r}")
    centres = np.arange(height)[:, None] + 0.5
    # +1 where a run of inside pixels starts in a row, -1 one past its end; the row's cumulative sum counts
    # the runs covering each pixel, so overlapping polygons unite.
    runs = np.zeros((height, width + 1), dtype=np.int32)
    for i, polygon in enumerate(polygons):
        coordinates = np.asarray(polygon, dtype=np.float64).ravel()
        if coordinates.size % 2 or not np.isfinite(coordinates).all():
            raise ValueError(f"polygons[{i}] must hold finite x, y pairs, got {coordinates.size} values")
        points = coordinates.reshape(-1, 2)
        if len(points) < 3:
            continue
        (x0, y0), (x1, y1) = points.T, np.roll(points, -1, axis=0).T
        # Half-open in y (one end <= centre < the other): a scanline through a vertex crosses it once, and
        # horizontal edges never cross.
        crossing = (y0 <= centres) != (y1 <= centres)
        with np.errstate(divide="ignore", invalid="ignore"):
            xs = np.where(crossing, x0 + (centres - y0) * (x1 - x0) / (y1 - y0), np.inf)
        if xs.shape[1] % 2:
            xs = np.pad(xs, ((0, 0), (0, 1)), constant_values=np.inf)
        xs.sort(axis=1)
        # Crossings pair up along a row (even-odd): inside from the 1st to the 2nd, the 3rd to the 4th, ...;
        # pixel u is in [start, end) when start <= u + 0.5 < end, i.e. ceil(start - 0.5) <= u < ceil(end - 0.5).
        starts, ends = xs[:, 0::2], xs[:, 1::2]
        inside = np.isfinite(ends)
        rows = np.broadcast_to(np.arange(height)[:, None], starts.shape)[inside]
        first = np.clip(np.ceil(starts[inside] - 0.5), 0, width).astype(np.int64)
        last = np.clip(np.ceil(ends[inside] - 0.5), 0, width).astype(np.int64)
        np.add.at(runs, (rows, first), 1)
        np.add.at(runs, (rows, last), -1)
    return np.cumsum(runs, axis=1)[:, :width] > 0


class Florence2(Grounder):
    """A native-transformers Florence-2 checkpoint (hub id or ``save_pretrained`` folder) as a grounder.

    Args:
        checkpoint: holds both ``Florence2ForConditionalGeneration`` and its processor.
        device: "auto" (CUDA when visible), "cpu", "cuda" or "cuda:N".
        max_new_tokens: the most tokens generated per query (each polygon vertex takes two).
        num_beams: beam width of the generation (Florence-2's own examples use 3).

    Raises:
        ValueError: a bad argument, or a checkpoint in the remote-code ``microsoft/Florence-2-*`` format.
        WeightsUnavailableError: the checkpoint is neither a folder nor in the Hugging Face cache.
    """

    def __init__(
        self,
        checkpoint: str = DEFAULT_CHECKPOINT,
        device: str = "auto",
        max_new_tokens: int = 1024,
        num_beams: int = 3,
    ):
        for name, value in (("max_new_tokens", max_new_tokens), ("num_beams", num_beams)):
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"grounder {NAME!r}: {name} must be an integer >= 1, got {value!r}")
        transformers = require_transformers()
        self.device = resolve_device(device)
        self.max_new_tokens = max_new_tokens
        self.num_beams = num_beams

        def load_model(path: str):
            try:
                return transformers.Florence2ForConditionalGeneration.from_pretrained(path)
            except ValueError as error:
                if "florence2_language" not in str(error):
                    raise
                raise ValueError(
                    f"grounder {NAME!r}: checkpoint {checkpoint!r} is in the remote-code Florence-2 format (text "
                    "model 'florence2_language'), which transformers' Florence2ForConditionalGeneration cannot "
                    f"read; use a converted one such as {DEFAULT_CHECKPOINT} or florence-community/Florence-2-large"
                ) from None

        self.model = load_pretrained(load_model, checkpoint, NAME).to(self.device).eval()
        self.processor = load_pretrained(transformers.AutoProcessor.from_pretrained, checkpoint, NAME)

    def generate_texts(self, rgbs: Sequence[np.ndarray], queries: Sequence[str]) -> list[str]:
        """The generated text of each image and query (location tokens kept), one ``generate`` call."""
        check_batch(rgbs, queries, None, None)
        rgbs = [check_rgb(rgb, f"rgbs[{i}]") for i, rgb in enumerate(rgbs)]
        prompts = [TASK + check_query(query, f"queries[{i}]") for i, query in enumerate(queries)]
        if not rgbs:
            return []
        inputs = self.processor(text=prompts, images=rgbs, padding=True, return_tensors="pt").to(self.device)
        with torch.inference_mode():
            generated = self.model.generate(
                **inputs, max_new_tokens=self.max_new_tokens, num_beams=self.num_beams, do_sample=False
            )
        # The location tokens are special tokens: skipping those would drop every polygon.
        return self.processor.batch_decode(generated, skip_special_tokens=False)

    def mask_from_text(self, text: str, height: int, width: int) -> np.ndarray:
        """The (height, width) mask of the polygons in one generated text."""
        parsed = self.processor.post_process_generation(text, task=TASK, image_size=(width, height))
        instances = parsed[TASK]["polygons"]  # per referred instance, its polygons
        return polygons_to_mask([polygon for polygons in instances for polygon in polygons], height, width)

    def predict_batch(
        self,
        rgbs: Sequence[np.ndarray],
        queries: Sequence[str],
        depths: Sequence[np.ndarray | None] | None = None,
        cameras: Sequence[Camera | None] | None = None,
    ) -> list[np.ndarray]:
        check_batch(rgbs, queries, depths, cameras)
        texts = self.generate_texts(rgbs, queries)
        return [self.mask_from_text(text, *rgb.shape[:2]) for text, rgb in zip(texts, rgbs, strict=True)]
