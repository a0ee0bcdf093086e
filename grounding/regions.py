"""From a per-pixel probability map to one object's mask.

A referring query names exactly one object, yet a thresholded probability map often holds, beside the
target, a few stray blobs on look-alikes (the same colour, the same shape). Those blobs cost IoU and,
when they outweigh a small target's own pixels, the whole query. ``most_probable_region`` keeps the
single connected region that carries the most probability mass, which is the model's own best guess at
*which* object is meant, and drops the rest.
"""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np

from grounding.base import Camera, Grounder, check_batch


def most_probable_region(probabilities: np.ndarray, threshold: float) -> np.ndarray:
    """The connected region of ``probabilities > threshold`` whose probabilities sum highest.

    ``probabilities``: (H, W) floats in [0, 1]. Regions are 4-connected. Returns an (H, W) bool mask,
    empty when no pixel exceeds ``threshold``.
    """
    probabilities = np.asarray(probabilities)
    if probabilities.ndim != 2 or not np.issubdtype(probabilities.dtype, np.floating):
        raise ValueError(
            f"probabilities must be an (H, W) float array, got shape {probabilities.shape} dtype {probabilities.dtype}"
        )
    if not 0.0 <= threshold < 1.0:
        raise ValueError(f"threshold must be in [0, 1), got {threshold}")
    foreground = np.ascontiguousarray(probabilities > threshold)
    # OpenCV labels a 640x480 map in about 1 ms; the masses are summed over the foreground only.
    count, labels = cv2.connectedComponents(foreground.view(np.uint8), connectivity=4)
    if count <= 2:  # the background and at most one region
        return foreground
    mass = np.bincount(labels[foreground], weights=probabilities[foreground], minlength=count)
    return labels == 1 + int(np.argmax(mass[1:]))


class ProbabilityMapGrounder(Grounder):
    """Base of grounders whose model scores pixels: ``predict_proba_batch`` gives each image's (H, W)
    probabilities, and the mask is the most probable region above ``threshold`` (``single_region``) or
    every pixel above it. Subclasses set ``threshold`` and ``single_region``."""

    threshold: float
    single_region: bool

    def predict_proba_batch(self, rgbs: Sequence[np.ndarray], queries: Sequence[str]) -> list[np.ndarray]:
        raise NotImplementedError

    def masks_from_probabilities(self, probabilities: Sequence[np.ndarray]) -> list[np.ndarray]:
        """The returned masks: the most probable region, or every pixel above the threshold."""
        if self.single_region:
            return [most_probable_region(p, self.threshold) for p in probabilities]
        return [p > self.threshold for p in probabilities]

    def predict_batch(
        self,
        rgbs: Sequence[np.ndarray],
        queries: Sequence[str],
        depths: Sequence[np.ndarray | None] | None = None,
        cameras: Sequence[Camera | None] | None = None,
    ) -> list[np.ndarray]:
        check_batch(rgbs, queries, depths, cameras)
        return self.masks_from_probabilities(self.predict_proba_batch(rgbs, queries))
