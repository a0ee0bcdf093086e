"""The ``Grounder`` interface, input checks shared by grounders, and the registry of grounders by name.

Importing this module stays light (numpy only): grounders are registered as ``"module:attribute"``
strings and imported only when ``load_grounder`` asks for them, so ``import grounding`` never pulls
in torch.
"""

from __future__ import annotations

import functools
import inspect
import types
from collections.abc import Callable, Mapping, Sequence
from typing import Any, Protocol, runtime_checkable

import numpy as np

from assets.plugins import PluginRegistry

Camera = Mapping[str, np.ndarray]  # {"intrinsics": K (3, 3), "pose": world-from-camera (4, 4)}


@runtime_checkable
class Grounder(Protocol):
    """Maps an RGB image and a referring query to a mask of the referred object.

    ``predict`` returns an (H, W) binary mask at the resolution of ``rgb``: bool, or integers or
    floats holding only 0 and 1 (see ``check_mask``). A probability map is not a mask: a model that
    scores pixels must threshold them itself (e.g. ``probs > 0.5``); values strictly between 0 and 1,
    NaN or inf are refused. ``depth`` (H, W) float32 metres and ``camera`` (``{"intrinsics",
    "pose"}``) are there for grounders that use geometry and may be ignored. ``predict_batch`` does
    the same for several images at once (faster for models that batch); a plug-in may leave it out,
    ``load_grounder`` then gives it ``BaseGrounder``'s loop over ``predict``.
    """

    def predict(
        self, rgb: np.ndarray, query: str, depth: np.ndarray | None = None, camera: Camera | None = None
    ) -> np.ndarray: ...

    def predict_batch(
        self,
        rgbs: Sequence[np.ndarray],
        queries: Sequence[str],
        depths: Sequence[np.ndarray | None] | None = None,
        cameras: Sequence[Camera | None] | None = None,
    ) -> list[np.ndarray]: ...


class BaseGrounder:
    """Convenience base: ``predict_batch`` as a loop over ``predict``; subclasses that batch override it."""

    def predict(
        self, rgb: np.ndarray, query: str, depth: np.ndarray | None = None, camera: Camera | None = None
    ) -> np.ndarray:
        raise NotImplementedError

    def predict_batch(
        self,
        rgbs: Sequence[np.ndarray],
        queries: Sequence[str],
        depths: Sequence[np.ndarray | None] | None = None,
        cameras: Sequence[Camera | None] | None = None,
    ) -> list[np.ndarray]:
        depths, cameras = check_batch(rgbs, queries, depths, cameras)
        return [self.predict(r, q, d, c) for r, q, d, c in zip(rgbs, queries, depths, cameras, strict=True)]


class BatchGrounder(BaseGrounder):
    """Base of grounders that run a batch as one model call: ``predict`` is ``predict_batch`` of one image."""

    def predict(
        self, rgb: np.ndarray, query: str, depth: np.ndarray | None = None, camera: Camera | None = None
    ) -> np.ndarray:
        return self.predict_batch([rgb], [query], [depth], [camera])[0]

    def predict_batch(
        self,
        rgbs: Sequence[np.ndarray],
        queries: Sequence[str],
        depths: Sequence[np.ndarray | None] | None = None,
        cameras: Sequence[Camera | None] | None = None,
    ) -> list[np.ndarray]:
        raise NotImplementedError


def check_rgb(rgb: np.ndarray, name: str = "rgb") -> np.ndarray:
    """Return ``rgb`` as an (H, W, 3) uint8 array, or raise ValueError saying what is wrong."""
    array = np.asarray(rgb)
    if array.ndim != 3 or array.shape[2] != 3 or array.shape[0] < 1 or array.shape[1] < 1:
        raise ValueError(f"{name} must have shape (H, W, 3), got {array.shape}")
    if array.dtype != np.uint8:
        raise ValueError(f"{name} must be uint8 (0..255), got dtype {array.dtype}")
    return array


def check_mask(mask: Any, shape: tuple[int, ...], name: str = "mask") -> np.ndarray:
    """Return ``mask`` as a bool array of ``shape``, or raise ValueError saying what is wrong.

    Accepted: bool; any integer dtype holding only 0 and 1; any float dtype holding exactly 0.0 and
    1.0. Refused: other dtypes (object, str, complex, ...), NaN or inf, any other value, and in
    particular a probability map (values strictly between 0 and 1), which its grounder must threshold.

    Args:
        mask: what a grounder returned.
        shape: the image's (H, W).
        name: what the message calls the mask (e.g. "mask returned by MyGrounder.predict").

    Returns:
        The mask as a bool array.

    Raises:
        ValueError: the shape, the dtype or a value is wrong; the message says which.
    """
    array = np.asarray(mask)
    if array.shape != tuple(shape):
        raise ValueError(f"{name} must have shape {tuple(shape)}, got {array.shape}")
    if array.dtype == np.bool_:
        return array
    if not (np.issubdtype(array.dtype, np.integer) or np.issubdtype(array.dtype, np.floating)):
        raise ValueError(f"{name} must be a bool, integer or float array holding only 0 and 1, got dtype {array.dtype}")
    if np.issubdtype(array.dtype, np.floating):
        nan, inf = int(np.isnan(array).sum()), int(np.isinf(array).sum())
        if nan or inf:
            raise ValueError(
                f"{name} ({array.dtype}) holds {nan} NaN and {inf} inf of {array.size} values; a mask is 0 or 1"
            )
        if ((array > 0) & (array < 1)).any():
            raise ValueError(
                f"{name} holds values strictly between 0 and 1 (min {array.min():g}, max {array.max():g}): a "
                "probability map, not a mask; the grounder must threshold it (e.g. probs > 0.5) and return 0/1"
            )
    if ((array != 0) & (array != 1)).any():
        raise ValueError(f"{name} values must be 0 or 1, got min {array.min():g}, max {array.max():g}")
    return array.astype(bool)


def check_query(query: str, name: str = "query") -> str:
    if not isinstance(query, str) or not query.strip():
        raise ValueError(f"{name} must be a non-empty string, got {query!r}")
    return query


def check_batch(
    rgbs: Sequence[np.ndarray],
    queries: Sequence[str],
    depths: Sequence[np.ndarray | None] | None,
    cameras: Sequence[Camera | None] | None,
) -> tuple[Sequence[np.ndarray | None], Sequence[Camera | None]]:
    """Check that the batch arguments have one entry per image; return depths/cameras with None filled in."""
    n = len(rgbs)
    if isinstance(queries, str) or len(queries) != n:
        raise ValueError(f"queries must be a sequence of {n} strings (one per image), got {queries!r}")
    depths = [None] * n if depths is None else depths
    cameras = [None] * n if cameras is None else cameras
    if len(depths) != n:
        raise ValueError(f"depths must have one entry per image ({n}), got {len(depths)}")
    if len(cameras) != n:
        raise ValueError(f"cameras must have one entry per image ({n}), got {len(cameras)}")
    return depths, cameras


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


HYBRID_PREFIX = "hybrid:"  # hybrid:DETECTOR+GROUNDER, the paper's rule with any two grounders


def grounder_factory(name: str) -> Callable[..., Grounder]:
    """What ``load_grounder(name)`` calls: the registered factory, a plug-in's, or for
    ``"hybrid:DETECTOR+GROUNDER"`` the paper's rule with those two (``grounding.hybrid``).

    Raises:
        ValueError: the name is unknown, or a hybrid name is malformed.
    """
    if isinstance(name, str) and name.startswith(HYBRID_PREFIX):
        detector, plus, referring = name[len(HYBRID_PREFIX) :].partition("+")
        if not (plus and detector and referring):
            raise ValueError(
                f"a general hybrid is named 'hybrid:DETECTOR+GROUNDER' (e.g. 'hybrid:grounded-sam+hifics-sim'), got {name!r}"
            )
        from grounding.hybrid import HybridGrounder

        return functools.partial(HybridGrounder.create, detector, referring)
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

    What it builds needs a callable ``predict``; one without ``predict_batch`` is given
    ``BaseGrounder.predict_batch`` (the loop over ``predict``) as a method of its own.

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
        try:
            grounder.predict_batch = types.MethodType(BaseGrounder.predict_batch, grounder)
        except AttributeError as error:  # __slots__ or a frozen dataclass: no attribute can be added
            raise ValueError(
                f"{name!r} built a {type(grounder).__name__}, which has predict but no predict_batch, and takes no "
                "new attribute to hold the loop over predict; subclass grounding.BaseGrounder or define predict_batch"
            ) from error
    return grounder
