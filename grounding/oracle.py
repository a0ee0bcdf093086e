"""The oracle grounder: returns the ground-truth target mask it is handed, the upper bound for grasping."""

from __future__ import annotations

from collections.abc import Sequence
from typing import ClassVar

import numpy as np

from grounding.base import Camera, Grounder, check_batch, check_query, check_rgb, predict_each


class OracleGrounder(Grounder):
    """Returns the target mask passed explicitly as ``target_mask`` (the env's ``info["target_mask"]``).

    The oracle is stateless: the privileged mask travels with each call, so it can never answer with a
    stale mask from an earlier episode. Its class attribute ``uses_target_mask`` is the privilege
    (``grounding.base.Grounder``); callers ask ``uses_ground_truth``::

        extra = {"target_mask": info["target_mask"]} if uses_ground_truth(grounder) else {}
        mask = grounder.predict(rgb, query, depth, camera, **extra)
    """

    uses_target_mask: ClassVar[bool] = True

    def predict(
        self,
        rgb: np.ndarray,
        query: str,
        depth: np.ndarray | None = None,
        camera: Camera | None = None,
        *,
        target_mask: np.ndarray | None = None,
    ) -> np.ndarray:
        rgb = check_rgb(rgb)
        check_query(query)
        if target_mask is None:
            raise ValueError(
                "the oracle grounder needs the ground-truth mask: call predict(..., target_mask=info['target_mask'])"
            )
        mask = np.asarray(target_mask)
        if mask.shape != rgb.shape[:2]:
            raise ValueError(f"target_mask must have the image's shape {rgb.shape[:2]}, got {mask.shape}")
        if mask.dtype != np.bool_ and not np.isin(mask, (0, 1)).all():
            raise ValueError("target_mask must be bool or hold only 0 and 1")
        return mask.astype(bool, copy=True)

    def predict_batch(
        self,
        rgbs: Sequence[np.ndarray],
        queries: Sequence[str],
        depths: Sequence[np.ndarray | None] | None = None,
        cameras: Sequence[Camera | None] | None = None,
        *,
        target_masks: Sequence[np.ndarray] | None = None,
    ) -> list[np.ndarray]:
        check_batch(rgbs, queries, depths, cameras)
        if target_masks is None or len(target_masks) != len(rgbs):
            raise ValueError(f"the oracle grounder needs target_masks, one per image ({len(rgbs)})")
        return predict_each(self.predict, rgbs, queries, depths, cameras, target_masks)
