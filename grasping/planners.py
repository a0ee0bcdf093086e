"""The grasp-planner registry: names to ``GraspSampler`` factories, and plug-ins as ``module:Class``.

``load_grasp_planner("antipodal")`` builds the built-in sampler; ``load_grasp_planner("pkg.mod:Cls")``
imports a plug-in. What is built needs a callable ``sample(observation, rng) -> list[GraspPose]``
(``grasping.sampler.GraspSampler``). Registered names are imported only when loaded, so an optional
planner's heavy dependencies (``contact-graspnet``: torch-geometric, torch-cluster) cost nothing until used.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from assets.plugins import PluginRegistry
from grasping.sampler import GraspSampler

DEFAULT_PLANNER = "antipodal"

_REGISTRY = PluginRegistry(
    "grasp planner",
    {
        "antipodal": "grasping.sampler:AntipodalGraspSampler",
        "contact-graspnet": "grasping.contact_graspnet:ContactGraspNetSampler",
    },
)


def register_grasp_planner(name: str, factory: Callable[..., GraspSampler] | str, *, overwrite: bool = False) -> None:
    """Register ``factory`` (a callable returning a GraspSampler, or ``"module:attribute"``) under ``name``."""
    _REGISTRY.register(name, factory, overwrite=overwrite)


def available_grasp_planners() -> tuple[str, ...]:
    """The registered grasp-planner names, sorted."""
    return _REGISTRY.names()


def load_grasp_planner(name: str, **kwargs: Any) -> GraspSampler:
    """Build the planner registered as ``name``, or a plug-in given as ``"package.module:ClassName"``;
    ``kwargs`` go to its factory (e.g. ``load_grasp_planner("antipodal", max_grasps=5)``)."""
    planner = _REGISTRY.factory(name)(**kwargs)
    if not callable(getattr(planner, "sample", None)):
        raise ValueError(
            f"{name!r} built a {type(planner).__name__}, which has no callable sample method; a grasp planner needs "
            "sample(observation: GraspObservation, rng: np.random.Generator) -> list[GraspPose]"
        )
    return planner
