"""An episode's state and its scoring, the paper's rules made automatic: SA per view from the round whose
mask was right, GA from the grasp's outcome, and an absent target's no-target answer scored apart.

The state keeps every per-view figure with a view axis (one entry per view, one view included); the
env's single-view observation and info drop that axis at the edge (``HiFiCSGraspEnv._info``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from hifics_sim.conditions import ConditionDraw

SA_STEP = 25.0  # points lost per attribute beyond the minimal query
GROUNDING, GRASP = 0, 1  # the episode's phases (the observation's ``phase``)


@dataclass(eq=False)
class Timings:
    """Wall-clock seconds spent in ``reset``, the grounding steps and the grasp step.

    Wall-clock time differs from run to run while the episode does not, so any two ``Timings``
    compare equal: determinism checks (``check_env``, tests) compare episodes, not clocks.
    """

    reset_s: float = 0.0
    ground_s: float = 0.0
    grasp_s: float = 0.0

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Timings)

    __hash__ = None  # type: ignore[assignment]

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


def segmentation_accuracy(correct_round: int | None) -> float:
    """The paper's SA: 100 for the minimal query, -25 per extra attribute, 0 if never grounded."""
    return 0.0 if correct_round is None else 100.0 - SA_STEP * correct_round


@dataclass
class EpisodeState:
    """What one episode has come to so far (``HiFiCSGraspEnv`` holds one from ``reset`` on).

    ``correct_round`` and each round of ``iou`` have one entry per view. ``sa`` and ``ga`` stay None
    until scored, and for an absent target for good (``no_target_correct`` and ``false_grasp`` say
    how it was answered).
    """

    views: int
    conditions: dict[str, str]
    condition_draw: ConditionDraw
    phrasing: str
    target_present: bool
    timings: Timings
    round: int = 0
    phase: int = GROUNDING
    correct_round: list[int | None] = field(default_factory=list)
    iou: list[list[float]] = field(default_factory=list)
    sa: float | None = None
    ga: float | None = None
    failure: str | None = None
    grasp_detail: str = ""
    grasp_query_round: int | None = None
    no_target_correct: bool | None = None
    false_grasp: bool | None = None
    terminated: bool = False

    def __post_init__(self) -> None:
        if not self.correct_round:
            self.correct_round = [None] * self.views

    @property
    def query_round(self) -> int:
        """The round whose queries the observation shows: the current one, or in the grasp phase the one
        that grounded the top view (or the last one tried)."""
        return self.round if self.phase == GROUNDING else self.grasp_query_round


def score_grounding_round(
    state: EpisodeState, ious: Sequence[float], ladder_lengths: Sequence[int], iou_threshold: float
) -> float:
    """Score one grounding round of a present target (its masks' IoU per view); returns the reward.

    A view is right from the first round whose IoU reaches ``iou_threshold`` while its ladder still
    had a query (camera-frame ladders differ by view; a view past its last query scores no more).
    Grounding ends when every view is right or the longest ladder has run out: SA is then the mean of
    the views' SA, the reward SA / 100, and the grasp phase starts with the top view's query.
    """
    round_index = state.round
    state.iou.append(list(ious))
    for view, iou in enumerate(ious):
        asked = round_index < ladder_lengths[view]
        if state.correct_round[view] is None and iou >= iou_threshold and asked:
            state.correct_round[view] = round_index
    if not (all(r is not None for r in state.correct_round) or round_index + 1 >= max(ladder_lengths)):
        state.round = round_index + 1
        return 0.0
    state.sa = float(np.mean([segmentation_accuracy(r) for r in state.correct_round]))
    top_round = state.correct_round[0]
    state.grasp_query_round = top_round if top_round is not None else round_index
    state.phase = GRASP
    return state.sa / 100.0


def score_absent_round(state: EpisodeState, ious: Sequence[float], masks: np.ndarray) -> float:
    """Score an absent target's one round: an empty mask in every view is the right answer and ends the
    episode without a grasp (reward 1); any other mask goes on to the grasp step, as a present target's
    would (reward 0)."""
    state.iou.append(list(ious))
    correct = not any(np.any(mask) for mask in masks)
    state.no_target_correct = correct
    state.grasp_query_round = 0
    if correct:
        state.false_grasp = False
        state.terminated = True
        return 1.0
    state.phase = GRASP
    return 0.0


def score_grasp(state: EpisodeState, success: bool, reason: str | None, detail: str, grasp_sent: bool) -> float:
    """Score the grasp step and end the episode; returns the reward (GA / 100, or 0 for an absent target,
    whose grasp counts apart: whatever it lifts, a grasp sent for an absent object is a false one)."""
    state.failure, state.grasp_detail, state.terminated = reason, detail, True
    if not state.target_present:
        state.false_grasp = grasp_sent
        return 0.0
    state.ga = 100.0 if success else 0.0
    return state.ga / 100.0


def episode_info_fields(state: EpisodeState) -> dict[str, Any]:
    """The scores and outcome of ``state`` as ``info`` reports them, per view (the env drops the view
    axis of a single-view episode)."""
    return {
        "sa": state.sa,
        "ga": state.ga,
        "failure": state.failure,
        "grasp_detail": state.grasp_detail,
        "conditions": dict(state.conditions),
        "condition_draw": state.condition_draw.as_dict(),
        "phrasing": state.phrasing,
        "target_present": state.target_present,
        "no_target_correct": state.no_target_correct,
        "false_grasp": state.false_grasp,
    }
