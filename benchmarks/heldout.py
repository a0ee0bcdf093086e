"""What the benchmark scripts share: the held-out scene seeds and the grounder they study by default.

The held-out seeds lie past the exported test scenes (``hifics-sim export-dataset`` uses at most 1000 per
level from ``SPLIT_SEED_BASE["test"]``), so no model was trained, validated or tuned on them. Level L's
seeds are ``HELD_OUT_SEED_BASE + SEEDS_PER_LEVEL * L + k`` for ``k < SEEDS_PER_LEVEL``: the level-3 scenes
start at 3,503,000.
"""

from __future__ import annotations

from hifics_sim.export import SPLIT_SEED_BASE

HELD_OUT_SEED_BASE = SPLIT_SEED_BASE["test"] + 500_000
SEEDS_PER_LEVEL = 1000
DEFAULT_GROUNDER = "hifics-sim"  # the shipped grounder


def held_out_seed(level: int, k: int) -> int:
    """The ``k``-th held-out scene seed of ``level`` (``0 <= k < SEEDS_PER_LEVEL``)."""
    if not 0 <= k < SEEDS_PER_LEVEL:
        raise ValueError(f"k must be in [0, {SEEDS_PER_LEVEL}), got {k}")
    return HELD_OUT_SEED_BASE + SEEDS_PER_LEVEL * level + k
