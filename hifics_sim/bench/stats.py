"""Interval estimates and paired tests for benchmark figures: pure functions of numbers, numpy only.

Every resampling function takes an explicit seed and sorts its input first, so the same multiset of
values gives the same interval whatever order the records came in. ``figure_seed`` turns a figure's
identity (grounder, split, figure path) into that seed, stable across processes and Python versions
(``hash()`` is salted per process, so it would not do).
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Sequence

import numpy as np

CONFIDENCE = 0.95
Z_95 = 1.959963984540054  # the standard normal's 97.5 % quantile
BOOTSTRAP_RESAMPLES = 2000
SIGN_FLIPS = 4999  # p-values resolve down to 1 / 5000
# The most resamples x values a resampling function holds at once (32 MB a float64 array of them): a long
# run's intervals then take memory bounded by this, not by its episodes times the resamples.
BLOCK_ELEMENTS = 1 << 22


def figure_seed(*identity: object) -> int:
    """A seed in [0, 2**63) from the parts naming a figure, e.g. ('hifics-sim', 'seen', 'by_cell', 1, 'fruit', 'sa')."""
    digest = hashlib.sha256("/".join(map(str, identity)).encode()).digest()
    return int.from_bytes(digest[:8], "little") >> 1


def wilson_interval(successes: int, n: int, z: float = Z_95) -> tuple[float, float]:
    """Wilson score interval of a success rate, as fractions in [0, 1].

    Unlike the normal approximation it stays inside [0, 1] and is not degenerate at 0 or n successes,
    which matters for GA cells of a few episodes and for a near-perfect oracle.
    """
    if not isinstance(n, int | np.integer) or n < 1:
        raise ValueError(f"n must be a positive integer, got {n!r}")
    if not 0 <= successes <= n:
        raise ValueError(f"successes must be in [0, n={n}], got {successes!r}")
    p = successes / n
    denominator = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denominator
    half = z / denominator * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return max(0.0, centre - half), min(1.0, centre + half)


def bootstrap_mean_interval(
    values: Sequence[float], seed: int, n_resamples: int = BOOTSTRAP_RESAMPLES
) -> tuple[float, float]:
    """Percentile bootstrap 95 % interval of the mean of ``values`` (resampled with replacement)."""
    ones = np.ones(len(values))
    return bootstrap_ratio_interval(values, ones, seed, n_resamples)


def bootstrap_ratio_interval(
    sums: Sequence[float], counts: Sequence[float], seed: int, n_resamples: int = BOOTSTRAP_RESAMPLES
) -> tuple[float, float]:
    """Percentile bootstrap 95 % interval of sum(sums) / sum(counts), resampling the (sum, count) pairs.

    A pooled mean over clustered samples: mIoU resamples episodes and pools the IoUs of those drawn
    (an episode's IoUs are not independent of each other, so resampling single IoUs would be too narrow).
    Resamples whose counts sum to zero (only episodes without samples drawn) are left out.
    """
    sums, counts = np.asarray(sums, dtype=float), np.asarray(counts, dtype=float)
    if sums.ndim != 1 or sums.shape != counts.shape or len(sums) == 0:
        raise ValueError(f"need two equally long non-empty 1-D sequences, got shapes {sums.shape} and {counts.shape}")
    if n_resamples < 1:
        raise ValueError(f"n_resamples must be positive, got {n_resamples!r}")
    order = np.lexsort((counts, sums))
    sums, counts = sums[order], counts[order]
    rng = np.random.default_rng(seed)
    drawn_sums, drawn_counts = np.empty(n_resamples), np.empty(n_resamples)
    # The resamples in blocks of rows (all at once, 100,000 episodes took 1.6 GB): the generator gives the
    # same numbers drawn row block by row block, so the interval is the same.
    rows = max(1, BLOCK_ELEMENTS // len(sums))
    for start in range(0, n_resamples, rows):
        draws = rng.integers(0, len(sums), size=(min(rows, n_resamples - start), len(sums)))
        drawn_sums[start : start + len(draws)] = sums[draws].sum(axis=1)
        drawn_counts[start : start + len(draws)] = counts[draws].sum(axis=1)
    kept = drawn_counts > 0
    if not kept.any():
        raise ValueError("every count is zero: the ratio is undefined")
    ratios = drawn_sums[kept] / drawn_counts[kept]
    return _percentiles(ratios)


def paired_bootstrap_interval(
    diffs: Sequence[float], seed: int, n_resamples: int = BOOTSTRAP_RESAMPLES
) -> tuple[float, float]:
    """95 % interval of the mean paired difference: episodes are resampled as pairs, so the scene's
    difficulty, shared by both sides, cancels out of every resample."""
    return bootstrap_mean_interval(diffs, seed, n_resamples)


def sign_flip_p_value(diffs: Sequence[float], seed: int, n: int = SIGN_FLIPS) -> float:
    """Two-sided p-value of 'no difference' by random sign flips of the paired differences.

    Under the null each pair's two outcomes are exchangeable, so each difference is as likely negated.
    Monte Carlo with the observed assignment counted in, so p >= 1 / (n + 1) and never 0; 1.0 when
    every difference is zero.
    """
    diffs = np.sort(np.asarray(diffs, dtype=float))
    if diffs.ndim != 1 or len(diffs) == 0:
        raise ValueError(f"need a non-empty 1-D sequence of differences, got shape {diffs.shape}")
    if n < 1:
        raise ValueError(f"n must be positive, got {n!r}")
    observed = abs(diffs.mean())
    total = diffs.sum()
    # Random bits, 8 per byte, are far cheaper to draw than random signs; flipping the set S of
    # differences turns the sum into total - 2 * sum(S).
    packed = np.random.default_rng(seed).integers(0, 256, size=(n, -(-len(diffs) // 8)), dtype=np.uint8)
    flipped = np.empty(n)
    rows = max(1, BLOCK_ELEMENTS // len(diffs))  # unpacked and multiplied by blocks: at once, 2 GB for 50,000
    for start in range(0, n, rows):
        bits = np.unpackbits(packed[start : start + rows], axis=1)[:, : len(diffs)]
        flipped[start : start + len(bits)] = np.abs(total - 2 * (bits @ diffs)) / len(diffs)
    # A relative tolerance: float sums of the same values in another order differ in the last bits.
    extreme = int(np.count_nonzero(flipped >= observed * (1 - 1e-12)))
    return (1 + extreme) / (1 + n)


def episodes_for_half_width(std: float, half_width: float, z: float = Z_95) -> int:
    """Episodes whose mean has a normal-approximation interval of at most ±``half_width`` (at least 1)."""
    if not std >= 0:
        raise ValueError(f"std must be non-negative, got {std!r}")
    if not half_width > 0:
        raise ValueError(f"half_width must be positive, got {half_width!r}")
    return max(1, math.ceil((z * std / half_width) ** 2))


def _percentiles(samples: np.ndarray) -> tuple[float, float]:
    tail = 100 * (1 - CONFIDENCE) / 2
    low, high = np.percentile(samples, [tail, 100 - tail])
    return float(low), float(high)
