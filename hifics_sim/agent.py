"""The reference referring-grasp pipeline: grounder -> mask -> grasp planner -> env action."""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np

from grasping import GraspPlanner, compute_grasp_plan
from grasping.sampler import resolve_planner
from grounding.base import check_mask
from hifics_sim.env import NO_GRASP


class RGSAgent:
    """Drives ``HiFiCS-Grasp-v0`` with any ``Grounder`` and (optionally) a custom ``GraspPlanner``.

    Grounding phase: the grounder turns each view's image and the query into a mask; with several
    views, all of a round's views go to ``predict_batch`` in one call, so a model runs them as one
    batch. Grasp phase:
    the top view's mask for the query the env reports (``obs["query"]``) goes with the top view's
    depth to the grasp planner; the best grasp becomes the action, or ``NO_GRASP`` when the plan is
    empty. A mask that is not binary (``grounding.base.check_mask``: e.g. a probability map, NaN)
    raises ValueError naming the grounder. Only an oracle grounder (class attribute
    ``uses_target_mask``) is given ``info["target_mask"]``; every other grounder sees the
    observation alone.

    ``planner``: the grasp planner (default: the antipodal sampler); ``sampler`` is its deprecated
    name, accepted with a DeprecationWarning for one release.
    """

    def __init__(
        self, grounder: Any, planner: GraspPlanner | None = None, seed: int = 0, *, sampler: GraspPlanner | None = None
    ) -> None:
        self.grounder = grounder
        self.planner = resolve_planner(planner, sampler, "RGSAgent")
        self.seed = seed
        self.last_plan = None  # the GraspPlan of the latest grasp phase, for figures and debugging
        self._masks: dict[str, np.ndarray] = {}

    @property
    def sampler(self) -> GraspPlanner | None:
        """Deprecated: the former name of ``planner``."""
        warnings.warn("RGSAgent.sampler is deprecated; use RGSAgent.planner", DeprecationWarning, stacklevel=2)
        return self.planner

    def _ground(self, obs: dict[str, Any], info: dict[str, Any], view: int | None) -> np.ndarray:
        rgb = obs["rgb"] if view is None else obs["rgb"][view]
        depth = obs["depth"] if view is None else obs["depth"][view]
        intrinsics = obs["intrinsics"] if view is None else obs["intrinsics"][view]
        pose = obs["camera_pose"] if view is None else obs["camera_pose"][view]
        camera = {"intrinsics": intrinsics, "pose": pose}
        kwargs = {}
        if getattr(self.grounder, "uses_target_mask", False):
            target = info["target_mask"]
            kwargs["target_mask"] = target if view is None else target[view]
        # Camera-frame position words give each view its own query (``view_queries``).
        query = obs["view_queries"][view] if view is not None and "view_queries" in obs else obs["query"]
        mask = self.grounder.predict(rgb, query, depth=depth, camera=camera, **kwargs)
        return check_mask(mask, rgb.shape[:2], f"mask returned by {type(self.grounder).__name__}.predict")

    def _ground_views(self, obs: dict[str, Any], info: dict[str, Any]) -> np.ndarray:
        """Every view of a round in one ``predict_batch`` call (a model runs them as one batch): (V, H, W)."""
        views = obs["rgb"].shape[0]
        if not callable(getattr(self.grounder, "predict_batch", None)):  # an object not built by load_grounder
            return np.stack([self._ground(obs, info, v) for v in range(views)])
        cameras = [{"intrinsics": obs["intrinsics"][v], "pose": obs["camera_pose"][v]} for v in range(views)]
        kwargs = {}
        if getattr(self.grounder, "uses_target_mask", False):
            kwargs["target_masks"] = list(info["target_mask"])
        queries = list(obs["view_queries"]) if "view_queries" in obs else [obs["query"]] * views
        masks = self.grounder.predict_batch(list(obs["rgb"]), queries, list(obs["depth"]), cameras, **kwargs)
        if len(masks) != views:
            raise ValueError(
                f"{type(self.grounder).__name__}.predict_batch returned {len(masks)} masks for {views} views"
            )
        name = f"{type(self.grounder).__name__}.predict_batch"
        return np.stack(
            [check_mask(m, obs["rgb"].shape[1:3], f"mask {v} returned by {name}") for v, m in enumerate(masks)]
        )

    def failure(self, info: dict[str, Any]) -> str | None:
        """The episode's failure reason (``info["failure"]``), with the planner's cause for a "no grasp"
        action: the env calls every such action ``no_grasp``; the plan says ``no_points`` (too few
        target points) or ``no_grasp`` (no feasible, collision-free grasp)."""
        if info["failure"] == "no_grasp" and self.last_plan is not None and self.last_plan.failure:
            return self.last_plan.failure
        return info["failure"]

    def act(self, obs: dict[str, Any], info: dict[str, Any]) -> dict[str, np.ndarray]:
        views = obs["rgb"].shape[0] if obs["rgb"].ndim == 4 else None
        if obs["phase"] == 0 and obs["round"] == 0:
            self._masks = {}
        if obs["phase"] == 0:
            if views is None:
                mask = self._ground(obs, info, None)
                top = mask
            else:
                mask = self._ground_views(obs, info)
                top = mask[0]
            self._masks[obs["query"]] = top
            return {"mask": mask.astype(np.uint8), "grasp": NO_GRASP.copy()}

        top = self._masks.get(obs["query"])
        if top is None:
            top = self._ground(obs, info, None if views is None else 0)
        depth = obs["depth"] if views is None else obs["depth"][0]
        intrinsics = obs["intrinsics"] if views is None else obs["intrinsics"][0]
        pose = obs["camera_pose"] if views is None else obs["camera_pose"][0]
        plan = compute_grasp_plan(top, depth, intrinsics, pose, rng=self.seed, planner=self.planner)
        self.last_plan = plan
        grasp = plan.grasps[0].to_action().astype(np.float32) if plan.grasps else NO_GRASP.copy()
        empty_mask = np.zeros(obs["depth"].shape, dtype=np.uint8)
        return {"mask": empty_mask, "grasp": grasp}
