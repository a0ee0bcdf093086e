"""The grounder contract: the ``Grounder`` base, the adapter for plug-ins with ``predict`` only, the
oracle's privilege, and the input checks shared by grounders.

A grounder implements ``predict_batch`` (``predict``, one image, is derived), or ``predict`` alone
(``predict_batch`` is then the loop over it). A plug-in needs no base class: ``load_grounder`` wraps an
object that has ``predict`` only in ``PredictAdapter``. The registry of grounders by name is
``grounding.registry``. Importing this module stays light (numpy only).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any, Protocol, runtime_checkable

import numpy as np

Camera = Mapping[str, np.ndarray]  # {"intrinsics": K (3, 3), "pose": world-from-camera (4, 4)}


@runtime_checkable
class Grounder(Protocol):
    """Maps RGB images and referring queries to masks of the referred objects; the base of grounders.

    ``predict_batch`` gives one (H, W) binary mask per image, at that image's resolution: bool, or integers
    or floats holding only 0 and 1 (see ``check_mask``). A probability map is not a mask: a model that
    scores pixels must threshold them itself (e.g. ``probs > 0.5``); values strictly between 0 and 1, NaN
    or inf are refused. ``depths`` ((H, W) float32 metres) and ``cameras`` (``{"intrinsics", "pose"}``)
    are there for grounders that use geometry and may be ignored. ``predict`` is the same for one image.

    A subclass implements ``predict_batch`` and inherits ``predict`` (a batch of one), or, for a model
    that works image by image, implements ``predict`` and inherits ``predict_batch`` (the loop over it,
    ``predict_each``). As a protocol it is also the type: any object with both methods is a ``Grounder``,
    and one with ``predict`` alone becomes one in a ``PredictAdapter`` (what ``load_grounder`` does).

    The oracle's privilege: a grounder whose class sets ``uses_target_mask = True`` is handed the
    ground-truth mask, ``target_mask=`` to ``predict`` and ``target_masks=`` (one per image) to
    ``predict_batch``; callers ask ``uses_ground_truth(grounder)``. No other grounder is given it.
    """

    def predict(
        self, rgb: np.ndarray, query: str, depth: np.ndarray | None = None, camera: Camera | None = None
    ) -> np.ndarray:
        """The mask of one image: ``predict_batch`` of a batch of one."""
        return self.predict_batch([rgb], [query], [depth], [camera])[0]

    def predict_batch(
        self,
        rgbs: Sequence[np.ndarray],
        queries: Sequence[str],
        depths: Sequence[np.ndarray | None] | None = None,
        cameras: Sequence[Camera | None] | None = None,
        *,
        target_masks: Sequence[np.ndarray] | None = None,
    ) -> list[np.ndarray]:
        """One mask per image, for its query: the loop over ``predict`` when a subclass implements that."""
        if type(self).predict is Grounder.predict:
            raise NotImplementedError(f"{type(self).__name__} must implement predict_batch (or predict)")
        return predict_each(self.predict, rgbs, queries, depths, cameras, target_masks)


BaseGrounder = Grounder  # deprecated: the former base of grounders implementing predict only; kept for plug-ins
BatchGrounder = Grounder  # deprecated: the former base of grounders implementing predict_batch


def predict_each(
    predict: Callable[..., np.ndarray],
    rgbs: Sequence[np.ndarray],
    queries: Sequence[str],
    depths: Sequence[np.ndarray | None] | None = None,
    cameras: Sequence[Camera | None] | None = None,
    target_masks: Sequence[np.ndarray] | None = None,
) -> list[np.ndarray]:
    """``predict_batch`` as a loop of ``predict`` (one image's mask) over the batch, after ``check_batch``.

    ``target_masks`` (a privileged grounder's, one per image) go to ``predict`` as ``target_mask=``.
    """
    depths, cameras = check_batch(rgbs, queries, depths, cameras)
    if target_masks is None:
        return [predict(r, q, d, c) for r, q, d, c in zip(rgbs, queries, depths, cameras, strict=True)]
    if len(target_masks) != len(rgbs):
        raise ValueError(f"target_masks must have one entry per image ({len(rgbs)}), got {len(target_masks)}")
    return [
        predict(r, q, d, c, target_mask=m)
        for r, q, d, c, m in zip(rgbs, queries, depths, cameras, target_masks, strict=True)
    ]


class PredictAdapter(Grounder):
    """A ``Grounder`` around an object that implements ``predict`` only: ``predict`` is the object's,
    ``predict_batch`` the loop over it (``predict_each``).

    ``load_grounder`` wraps such a plug-in in one; the plug-in itself is ``wrapped``. Every other attribute
    is the plug-in's (read, set and deleted through the adapter), so its settings and its
    ``uses_target_mask`` are seen as they are; messages name the plug-in's class (``grounder_name``).
    """

    def __init__(self, wrapped: Any) -> None:
        if not callable(getattr(wrapped, "predict", None)):
            raise ValueError(f"{type(wrapped).__name__} has no callable predict method")
        object.__setattr__(self, "wrapped", wrapped)

    def __getattr__(self, name: str) -> Any:
        try:  # not self.wrapped: before __init__ has run (copy, pickle) that would look itself up again
            wrapped = self.__dict__["wrapped"]
        except KeyError:
            raise AttributeError(name) from None
        return getattr(wrapped, name)

    def __setattr__(self, name: str, value: Any) -> None:
        setattr(self.wrapped, name, value)

    def __delattr__(self, name: str) -> None:
        delattr(self.wrapped, name)

    def __repr__(self) -> str:
        return f"PredictAdapter({self.wrapped!r})"

    def predict(self, *args: Any, **kwargs: Any) -> np.ndarray:
        return self.wrapped.predict(*args, **kwargs)

    def predict_batch(
        self,
        rgbs: Sequence[np.ndarray],
        queries: Sequence[str],
        depths: Sequence[np.ndarray | None] | None = None,
        cameras: Sequence[Camera | None] | None = None,
        *,
        target_masks: Sequence[np.ndarray] | None = None,
    ) -> list[np.ndarray]:
        return predict_each(self.wrapped.predict, rgbs, queries, depths, cameras, target_masks)


def uses_ground_truth(grounder: Any) -> bool:
    """Whether ``grounder`` is handed the ground-truth mask (the oracle): its class's ``uses_target_mask``."""
    return bool(getattr(grounder, "uses_target_mask", False))


def grounder_name(grounder: Any) -> str:
    """The class name messages give ``grounder``: inside a ``PredictAdapter``, the plug-in's own."""
    return type(grounder.wrapped if isinstance(grounder, PredictAdapter) else grounder).__name__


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
