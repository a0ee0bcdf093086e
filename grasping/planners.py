"""The grasp-planner registry: names to ``GraspPlanner`` factories, and plug-ins as ``module:Class``.

``load_grasp_planner("antipodal")`` builds the built-in antipodal sampler; ``load_grasp_planner("pkg.mod:Cls")``
imports a plug-in. What is built needs a callable ``sample(observation, rng) -> list[GraspPose]``
(``grasping.sampler.GraspPlanner``). Registered names are imported only when loaded, so an optional
planner's heavy dependencies (``contact-graspnet``: torch-geometric, torch-cluster) cost nothing until used.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from assets.plugins import PluginRegistry
from grasping.sampler import GraspPlanner

DEFAULT_PLANNER = "antipodal"

_REGISTRY = PluginRegistry(
    "grasp planner",
    {
        "antipodal": "grasping.sampler:AntipodalGraspSampler",
        "contact-graspnet": "grasping.contact_graspnet:ContactGraspNetSampler",
    },
)


def register_grasp_planner(name: str, factory: Callable[..., GraspPlanner] | str, *, overwrite: bool = False) -> None:
    """Register ``factory`` (a callable returning a GraspPlanner, or ``"module:attribute"``) under ``name``."""
    _REGISTRY.register(name, factory, overwrite=overwrite)


def available_grasp_planners() -> tuple[str, ...]:
    """The registered grasp-planner names, sorted."""
    return _REGISTRY.names()


def load_grasp_planner(name: str, **kwargs: Any) -> GraspPlanner:
    """Build the planner registered as ``name``, or a plug-in given as ``"package.module:ClassName"``.

    Args:
        name: a registered name (``antipodal``, ``contact-graspnet``) or ``"package.module:ClassName"``.
        **kwargs: passed to its factory, e.g. ``load_grasp_planner("antipodal", max_grasps=5)``.

    Returns:
        The planner: anything with ``sample(observation, rng) -> list[GraspPose]``.

    Raises:
        ValueError: the name is unknown, or what it builds has no ``sample``.
        ImportError: an optional planner's package is missing (the message says how to install it).
    """
    planner = _REGISTRY.factory(name)(**kwargs)
    if not callable(getattr(planner, "sample", None)):
        raise ValueError(
            f"{name!r} built a {type(planner).__name__}, which has no callable sample method; a grasp planner needs "
            "sample(observation: GraspObservation, rng: np.random.Generator) -> list[GraspPose]"
        )
    return planner
