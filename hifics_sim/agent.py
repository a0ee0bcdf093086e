"""The reference referring-grasp pipeline: grounder -> mask -> grasp planner -> env action."""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np

from grasping import GraspPlanner, compute_grasp_plan
from grasping.sampler import resolve_planner
from grounding.base import check_mask, grounder_name, uses_ground_truth
from hifics_sim.env import NO_GRASP


class RGSAgent:
    """Drives ``HiFiCS-Grasp-v0`` with any ``Grounder`` and (optionally) a custom ``GraspPlanner``.

    Grounding phase: the grounder turns each view's image and the query into a mask; with several
    views, all of a round's views go to ``predict_batch`` in one call, so a model runs them as one
    batch. Grasp phase:
    the top view's mask for the query the env reports (``obs["query"]``) goes with the top view's
    depth to the grasp planner; the best grasp becomes the action, or ``NO_GRASP`` when the plan is
    empty. A mask that is not binary (``grounding.base.check_mask``: e.g. a probability map, NaN)
    raises ValueError naming the grounder. Only an oracle grounder (``grounding.base.uses_ground_truth``:
    its class attribute ``uses_target_mask``) is given ``info["target_mask"]``; every other grounder sees
    the observation alone.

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

    def _ground(self, views: dict[str, np.ndarray], obs: dict[str, Any], info: dict[str, Any], view: int) -> np.ndarray:
        """One view's mask from ``predict``."""
        rgb = views["rgb"][view]
        camera = {"intrinsics": views["intrinsics"][view], "pose": views["camera_pose"][view]}
        kwargs = {}
        if uses_ground_truth(self.grounder):
            kwargs["target_mask"] = _with_view_axis(info["target_mask"], single=obs["rgb"].ndim == 3)[view]
        query = _view_queries(obs, len(views["rgb"]))[view]
        mask = self.grounder.predict(rgb, query, depth=views["depth"][view], camera=camera, **kwargs)
        return check_mask(mask, rgb.shape[:2], f"mask returned by {grounder_name(self.grounder)}.predict")

    def _ground_round(self, views: dict[str, np.ndarray], obs: dict[str, Any], info: dict[str, Any]) -> np.ndarray:
        """Every view's mask of a round, (V, H, W): with several views in one ``predict_batch`` call (a
        model runs them as one batch), one view from ``predict``."""
        count = len(views["rgb"])
        if count == 1 or not callable(getattr(self.grounder, "predict_batch", None)):  # not built by load_grounder
            return np.stack([self._ground(views, obs, info, v) for v in range(count)])
        cameras = [{"intrinsics": views["intrinsics"][v], "pose": views["camera_pose"][v]} for v in range(count)]
        kwargs = {}
        if uses_ground_truth(self.grounder):
            kwargs["target_masks"] = list(info["target_mask"])
        rgbs, depths = list(views["rgb"]), list(views["depth"])
        masks = self.grounder.predict_batch(rgbs, _view_queries(obs, count), depths, cameras, **kwargs)
        if len(masks) != count:
            raise ValueError(
                f"{grounder_name(self.grounder)}.predict_batch returned {len(masks)} masks for {count} views"
            )
        name = f"{grounder_name(self.grounder)}.predict_batch"
        shape = views["rgb"].shape[1:3]
        return np.stack([check_mask(m, shape, f"mask {v} returned by {name}") for v, m in enumerate(masks)])

    def failure(self, info: dict[str, Any]) -> str | None:
        """The episode's failure reason (``info["failure"]``), with the planner's cause for a "no grasp"
        action: the env calls every such action ``no_grasp``; the plan says ``no_points`` (too few
        target points) or ``no_grasp`` (no feasible, collision-free grasp)."""
        if info["failure"] == "no_grasp" and self.last_plan is not None and self.last_plan.failure:
            return self.last_plan.failure
        return info["failure"]

    def act(self, obs: dict[str, Any], info: dict[str, Any]) -> dict[str, np.ndarray]:
        single = obs["rgb"].ndim == 3
        views = {key: _with_view_axis(obs[key], single) for key in ("rgb", "depth", "intrinsics", "camera_pose")}
        if obs["phase"] == 0 and obs["round"] == 0:
            self._masks = {}
        if obs["phase"] == 0:
            masks = self._ground_round(views, obs, info)
            self._masks[obs["query"]] = masks[0]
            return {"mask": (masks[0] if single else masks).astype(np.uint8), "grasp": NO_GRASP.copy()}

        top = self._masks.get(obs["query"])
        if top is None:
            top = self._ground(views, obs, info, 0)
        depth, intrinsics, pose = views["depth"][0], views["intrinsics"][0], views["camera_pose"][0]
        plan = compute_grasp_plan(top, depth, intrinsics, pose, rng=self.seed, planner=self.planner)
        self.last_plan = plan
        grasp = plan.grasps[0].to_action().astype(np.float32) if plan.grasps else NO_GRASP.copy()
        empty_mask = np.zeros(obs["depth"].shape, dtype=np.uint8)
        return {"mask": empty_mask, "grasp": grasp}


def _with_view_axis(values: np.ndarray, single: bool) -> np.ndarray:
    """An observation entry with a leading view axis (a single-view observation has none)."""
    return values[None] if single else values


def _view_queries(obs: dict[str, Any], count: int) -> list[str]:
    """Each view's query: camera-frame position words give each view its own (``view_queries``)."""
    return list(obs["view_queries"]) if "view_queries" in obs else [obs["query"]] * count
