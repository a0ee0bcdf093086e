"""Grasp synthesis from a mask and one RGB-D view: point clouds, grasp planners, grasp poses.

A grasp planner is a ``GraspPlanner`` (``sample(observation, rng) -> list[GraspPose]``), passed as
``planner=``; the built-in one is the antipodal sampler, ``AntipodalGraspSampler``. ``GraspSampler``
is a deprecated alias of ``GraspPlanner``. The executor and IK (``GraspExecutor``, ``TcpIK``, ...)
need mink and a physics model; they load on first access.
"""

from grasping.pointcloud import backproject, mask_to_points, scene_points, validate_rgbd
from grasping.pose import MAX_WIDTH, GraspPose
from grasping.sampler import (
    FAILURE_NO_GRASP,
    FAILURE_NO_POINTS,
    AntipodalGraspSampler,
    GraspObservation,
    GraspPlan,
    GraspPlanner,
    compute_grasp_plan,
    observe,
    plan_grasp,
)
from grasping.visualize import draw_grasp, plot_grasp_3d

__all__ = [
    "FAILURE_REASONS",
    "GraspExecutor",
    "GraspOutcome",
    "IKResult",
    "RobotHandles",
    "TcpIK",
    "FAILURE_NO_GRASP",
    "FAILURE_NO_POINTS",
    "MAX_WIDTH",
    "AntipodalGraspSampler",
    "GraspObservation",
    "GraspPlan",
    "GraspPlanner",
    "GraspPose",
    "backproject",
    "compute_grasp_plan",
    "draw_grasp",
    "mask_to_points",
    "observe",
    "plan_grasp",
    "plot_grasp_3d",
    "scene_points",
    "validate_rgbd",
]

_LAZY = {
    "FAILURE_REASONS": "grasping.executor",
    "GraspExecutor": "grasping.executor",
    "GraspOutcome": "grasping.executor",
    "RobotHandles": "grasping.executor",
    "IKResult": "grasping.ik",
    "TcpIK": "grasping.ik",
}


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    if name == "GraspSampler":  # the former name of GraspPlanner, kept for one release
        import warnings

        warnings.warn("grasping.GraspSampler is deprecated; use GraspPlanner", DeprecationWarning, stacklevel=2)
        return GraspPlanner
    raise AttributeError(f"module 'grasping' has no attribute {name!r}")
