"""The registry of grounders by name: ``load_grounder``, ``register_grounder``, ``available_grounders``.

Every grounder is registered as a ``"module:attribute"`` string, imported only when ``load_grounder``
asks for it: this module imports no grounder, so ``import grounding`` never pulls in torch, and a grounder
module may import the registry (``hybrid`` builds its two slots by name) without a circle. A family of
names sharing a prefix (``hybrid:DETECTOR+GROUNDER``) is registered the same way, as the
``"module:attribute"`` of a function from the whole name to the factory.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable
from typing import Any

from assets.plugins import PluginRegistry, import_attribute
from grounding.base import Grounder, PredictAdapter

# name -> factory, or "module:attribute" (imported on first use); see load_grounder.
_REGISTRY = PluginRegistry(
    "grounder",
    {
        "oracle": "grounding.oracle:OracleGrounder",
        "hifics": "grounding.hifics:HiFiCSGrounder.from_checkpoint",
        "hifics-sim": "grounding.hifics:load_sim_grounder",
        "proposals": "grounding.proposals:ObjectProposer",
        "clip-zeroshot": "grounding.clip_zeroshot:ClipZeroShotGrounder.create",
        "hybrid": "grounding.hybrid:HybridGrounder.create",
        # The model zoo (pip install -e '.[zoo]'): pretrained on the web, loaded from the Hugging Face cache.
        "grounded-sam": "grounding.zoo.grounded_sam:GroundedSAM",
        "owlv2-sam": "grounding.zoo.owlv2_sam:OWLv2SAM",
        "clipseg": "grounding.zoo.clipseg:CLIPSeg",
        "florence2": "grounding.zoo.florence2:Florence2",
    },
)

# prefix -> "module:attribute" of a function taking the whole name and returning its factory.
_PREFIXES = {
    "hybrid:": "grounding.hybrid:HybridGrounder.named",  # hybrid:DETECTOR+GROUNDER, the paper's rule with any two
}


def register_grounder(name: str, factory: Callable[..., Grounder] | str, *, overwrite: bool = False) -> None:
    """Register ``factory`` under ``name``, so that ``load_grounder(name)`` and ``--grounder name`` build it.

    Args:
        name: the grounder's name.
        factory: a callable returning a Grounder, or ``"module:attribute"`` (imported on first use).
        overwrite: replace a grounder already registered under ``name``.

    Raises:
        ValueError: ``name`` is taken and ``overwrite`` is False.
    """
    _REGISTRY.register(name, factory, overwrite=overwrite)


def available_grounders() -> tuple[str, ...]:
    """The registered grounder names.

    Returns:
        The names, sorted.
    """
    return _REGISTRY.names()


def grounder_factory(name: str) -> Callable[..., Grounder]:
    """What ``load_grounder(name)`` calls: the registered factory, a plug-in's, or for a prefixed name
    (``"hybrid:DETECTOR+GROUNDER"``) the one its prefix's function makes of it.

    Raises:
        ValueError: the name is unknown, or a prefixed name is malformed.
    """
    if isinstance(name, str):
        for prefix, named in _PREFIXES.items():
            if name.startswith(prefix):
                return import_attribute(named)(name)
    return _REGISTRY.factory(name)


def accepts_keyword(factory: Callable[..., Any], keyword: str) -> bool:
    """Whether ``factory`` names ``keyword`` among its parameters.

    A bare ``**kwargs`` does not count: it says nothing about what the factory does with a keyword
    (``ObjectProposer``'s are its config's fields and refuse ``device``), so the run's ``--device`` goes
    only to factories that declare a ``device``; the others (oracle, proposals: numpy on the CPU) run
    where they run whatever ``--device`` says.
    """
    try:
        parameters = inspect.signature(factory).parameters.values()
    except (TypeError, ValueError):  # a builtin or C callable without a signature
        return False
    return any(
        p.name == keyword and p.kind in (inspect.Parameter.POSITIONAL_OR_KEYWORD, inspect.Parameter.KEYWORD_ONLY)
        for p in parameters
    )


def load_grounder(name: str, **kwargs: Any) -> Grounder:
    """Build the grounder registered as ``name``, or a plug-in given as ``"package.module:ClassName"``.

    What it builds needs a callable ``predict``; one without ``predict_batch`` is returned in a
    ``PredictAdapter``, whose ``predict_batch`` is the loop over its ``predict`` (the plug-in itself is the
    adapter's ``wrapped``, and its attributes read through the adapter).

    Args:
        name: a registered name (``available_grounders()``) or ``"package.module:ClassName"``.
        **kwargs: passed to the factory, e.g. ``load_grounder("hifics", checkpoint="model.safetensors")``.

    Returns:
        The grounder.

    Raises:
        ValueError: ``name`` is neither registered nor importable, or what it builds has no ``predict``.
    """
    grounder = grounder_factory(name)(**kwargs)
    if not callable(getattr(grounder, "predict", None)):
        raise ValueError(
            f"{name!r} built a {type(grounder).__name__}, which has no callable predict method; a grounder needs "
            "predict(rgb, query, depth=None, camera=None) returning an (H, W) binary mask"
        )
    if not callable(getattr(grounder, "predict_batch", None)):
        grounder = PredictAdapter(grounder)
    return grounder
