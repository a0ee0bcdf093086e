"""``hybrid``: the paper's GroundedSAM + HiFi-CS rule (its best real-world result, Ov-SA 90.33).

An open-set detector proposes instance masks for the query; a referring segmenter (HiFi-CS) draws
its own mask; the answer is the one of the detector's top ``top_k`` (3) proposals that overlaps the
segmenter's mask most. Why the two together beat either alone:

- The detector's masks are whole, crisp instances, but its text conditioning is shallow: it finds
  "apples" well and "the small red apple on the left" poorly.
- HiFi-CS reads every attribute and position, but its mask comes from a 1/16-resolution patch grid
  and may be blobby, partial or spill onto a neighbour.
- So the detector narrows the choice to a few plausible instances and HiFi-CS's mask only has to
  say which: the output keeps the detector's boundary (higher IoU) and HiFi-CS's understanding of
  the query. The price: a target outside the top ``top_k`` cannot be chosen.

Here both slots take any implementation. The default proposal source is ``clip-zeroshot``: the
class-agnostic RGB-D proposals ranked by CLIP similarity to the query, the text-conditioned
GroundedSAM analogue. (The class-agnostic ``proposals`` ranking alone would be a poor detector:
its top three among 15 objects rarely hold the target.) A level-L scene holds L objects of each
category, so at level 3 a category-aware top 3 holds exactly the target's same-category
distractors, and the referring segmenter has to pick among them: the case the paper built the rule
for. The default referring segmenter is ``hifics-sim`` (HiFi-CS on the project's CLIP). A real
GroundedSAM goes into the ``proposals`` slot as any object with ``propose(rgb, depth, camera, k,
query)`` returning bool masks best first, or as a registered grounder name that builds one.

Overlap is IoU: a raw intersection would favour the largest proposal. When the segmenter's mask
overlaps no candidate, the best-ranked candidate is returned (the detector's own answer); with no
proposals at all, the segmenter's mask is.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from grounding.base import Camera, Grounder, check_batch, check_query, check_rgb
from grounding.proposals import ProposalSource, check_proposal_source
from grounding.registry import accepts_keyword, grounder_factory, load_grounder

PREFIX = "hybrid:"  # hybrid:DETECTOR+GROUNDER, the registry's prefix for the paper's rule with any two


def best_overlap(candidates: Sequence[np.ndarray], reference: np.ndarray) -> int:
    """Index of the candidate with the highest IoU with ``reference``: the first on ties, -1 if none."""
    reference = np.asarray(reference, dtype=bool)
    ious = []
    for mask in candidates:
        union = np.count_nonzero(mask | reference)
        ious.append(np.count_nonzero(mask & reference) / union if union else 0.0)
    return int(np.argmax(ious)) if ious else -1


def _build(spec: Any, kwargs: Mapping[str, Any] | None, name: str, device: str | None = None) -> Any:
    if isinstance(spec, str):
        kwargs = dict(kwargs or {})
        if device is not None and "device" not in kwargs and accepts_keyword(grounder_factory(spec), "device"):
            kwargs["device"] = device
        return load_grounder(spec, **kwargs)
    if kwargs:
        raise ValueError(f"{name}_kwargs only apply when {name} is a registered name, not a {type(spec).__name__}")
    return spec


class HybridGrounder(Grounder):
    """Among the top ``top_k`` proposals of ``proposals`` for the query, the one that best overlaps
    ``grounder``'s mask (module docstring)."""

    def __init__(self, proposals: ProposalSource, grounder: Grounder, top_k: int = 3) -> None:
        self.proposals = check_proposal_source(proposals)
        if not isinstance(grounder, Grounder):
            raise ValueError(f"grounder must be a Grounder (predict, predict_batch), got {type(grounder).__name__}")
        if isinstance(top_k, bool) or not isinstance(top_k, int) or top_k < 1:
            raise ValueError(f"top_k must be a positive int, got {top_k!r}")
        self.grounder = grounder
        self.top_k = top_k

    @classmethod
    def create(
        cls,
        proposals: ProposalSource | str = "clip-zeroshot",
        grounder: Grounder | str = "hifics-sim",
        top_k: int = 3,
        proposals_kwargs: Mapping[str, Any] | None = None,
        grounder_kwargs: Mapping[str, Any] | None = None,
        device: str | None = None,
    ) -> HybridGrounder:
        """The registry's ``hybrid``, and ``hybrid:DETECTOR+GROUNDER``: each slot a registered name (built with
        its ``*_kwargs``) or an object, e.g. ``load_grounder("hybrid", proposals="grounded-sam",
        grounder="hifics-sim")``; ``device`` goes to each named slot that takes one."""
        return cls(
            _build(proposals, proposals_kwargs, "proposals", device),
            _build(grounder, grounder_kwargs, "grounder", device),
            top_k,
        )

    @classmethod
    def named(cls, name: str) -> Callable[..., HybridGrounder]:
        """The registry's ``hybrid:DETECTOR+GROUNDER``: ``create`` with those two registered names as the slots.

        Raises:
            ValueError: ``name`` is not ``hybrid:`` and two names joined by ``+``.
        """
        detector, plus, referring = name.removeprefix(PREFIX).partition("+")
        if not (name.startswith(PREFIX) and plus and detector and referring):
            raise ValueError(
                f"a general hybrid is named 'hybrid:DETECTOR+GROUNDER' (e.g. 'hybrid:grounded-sam+hifics-sim'), got {name!r}"
            )
        return functools.partial(cls.create, detector, referring)

    def choose(
        self, rgb: np.ndarray, query: str, reference: np.ndarray, depth: np.ndarray | None, camera: Camera | None
    ) -> np.ndarray:
        """The paper's rule for one image, given the referring segmenter's mask ``reference``."""
        candidates = self.proposals.propose(rgb, depth, camera, self.top_k, query)
        reference = np.asarray(reference, dtype=bool)
        if reference.shape != np.shape(rgb)[:2]:
            raise ValueError(f"the grounder returned a {reference.shape} mask for a {np.shape(rgb)[:2]} image")
        if not candidates:
            return reference
        return np.asarray(candidates[best_overlap(candidates, reference)], dtype=bool)

    def predict_batch(
        self,
        rgbs: Sequence[np.ndarray],
        queries: Sequence[str],
        depths: Sequence[np.ndarray | None] | None = None,
        cameras: Sequence[Camera | None] | None = None,
    ) -> list[np.ndarray]:
        depths, cameras = check_batch(rgbs, queries, depths, cameras)
        for i, (rgb, query) in enumerate(zip(rgbs, queries, strict=True)):
            check_rgb(rgb, f"rgbs[{i}]")
            check_query(query, f"queries[{i}]")
        references = self.grounder.predict_batch(rgbs, queries, depths, cameras)
        return [
            self.choose(r, q, m, d, c) for r, q, m, d, c in zip(rgbs, queries, references, depths, cameras, strict=True)
        ]
