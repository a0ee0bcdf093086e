"""The grasp-planner registry: names to ``GraspSampler`` factories, and plug-ins as ``module:Class``.

``load_grasp_planner("antipodal")`` builds the built-in sampler; ``load_grasp_planner("pkg.mod:Cls")``
imports a plug-in. What is built needs a callable ``sample(observation, rng) -> list[GraspPose]``
(``grasping.sampler.GraspSampler``). Registered names are imported only when loaded, so an optional
planner's heavy dependencies (``contact-graspnet``: torch, torch-geometric) cost nothing until used.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any

from grasping.sampler import GraspSampler

DEFAULT_PLANNER = "antipodal"

# name -> factory, or "module:attribute" (imported on first use)
_REGISTRY: dict[str, Callable[..., GraspSampler] | str] = {
    "antipodal": "grasping.sampler:AntipodalGraspSampler",
    "contact-graspnet": "grasping.contact_graspnet:ContactGraspNetSampler",
}


def register_grasp_planner(name: str, factory: Callable[..., GraspSampler] | str, *, overwrite: bool = False) -> None:
    """Register ``factory`` (a callable returning a GraspSampler, or ``"module:attribute"``) under ``name``."""
    if not isinstance(name, str) or not name or ":" in name:
        raise ValueError(f"grasp planner name must be a non-empty string without ':', got {name!r}")
    if not (callable(factory) or (isinstance(factory, str) and ":" in factory)):
        raise ValueError(f"factory for {name!r} must be callable or 'module:attribute', got {factory!r}")
    if name in _REGISTRY and not overwrite:
        raise ValueError(f"grasp planner {name!r} is already registered (pass overwrite=True to replace it)")
    _REGISTRY[name] = factory


def available_grasp_planners() -> tuple[str, ...]:
    """The registered grasp-planner names, sorted."""
    return tuple(sorted(_REGISTRY))


def load_grasp_planner(name: str, **kwargs: Any) -> GraspSampler:
    """Build the planner registered as ``name``, or a plug-in given as ``"package.module:ClassName"``."""
    if not isinstance(name, str) or not name:
        raise ValueError(f"grasp planner name must be a non-empty string, got {name!r}")
    if name in _REGISTRY:
        factory = _REGISTRY[name]
    elif ":" in name:
        factory = name
    else:
        raise ValueError(
            f"unknown grasp planner {name!r}; known: {', '.join(available_grasp_planners())} "
            "(or give a plug-in as 'package.module:ClassName')"
        )
    if isinstance(factory, str):
        factory = _import_attribute(factory, name)
    planner = factory(**kwargs)
    if not callable(getattr(planner, "sample", None)):
        raise ValueError(
            f"{name!r} built a {type(planner).__name__}, which has no callable sample method; a grasp planner needs "
            "sample(observation: GraspObservation, rng: np.random.Generator) -> list[GraspPose]"
        )
    return planner


def _import_attribute(spec: str, name: str) -> Callable[..., GraspSampler]:
    module_name, _, attribute_path = spec.partition(":")
    if not module_name or not attribute_path:
        raise ValueError(f"plug-in must look like 'package.module:ClassName', got {spec!r}")
    try:
        target: Any = importlib.import_module(module_name)
    except ImportError as error:
        raise ValueError(f"grasp planner {name!r}: cannot import module {module_name!r}: {error}") from error
    for part in attribute_path.split("."):
        try:
            target = getattr(target, part)
        except AttributeError as error:
            raise ValueError(f"grasp planner {name!r}: module {module_name!r} has no {attribute_path!r}") from error
    if not callable(target):
        raise ValueError(f"grasp planner {name!r}: {spec!r} is not callable")
    return target
