"""From a per-pixel probability map to one object's mask.

A referring query names exactly one object, yet a thresholded probability map often holds, beside the
target, a few stray blobs on look-alikes (the same colour, the same shape). Those blobs cost IoU and,
when they outweigh a small target's own pixels, the whole query. ``most_probable_region`` keeps the
single connected region that carries the most probability mass, which is the model's own best guess at
*which* object is meant, and drops the rest.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage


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
    labels, count = ndimage.label(probabilities > threshold)
    if count <= 1:
        return labels > 0
    mass = ndimage.sum_labels(probabilities, labels, index=np.arange(1, count + 1))
    return labels == 1 + int(np.argmax(mass))
