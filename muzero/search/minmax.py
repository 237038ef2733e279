"""Min-max normalisation of Q over the whole tree of one search (MuZero App. B; FIDELITY 3.4)."""

from __future__ import annotations

import numpy as np

from ._jit import njit_inline


def initial_bounds(known_bounds: tuple[float, float] | None) -> tuple[float, float]:
    """(min, max) the statistics start from: the known bounds, or the empty range (+inf, -inf)."""
    if known_bounds is None:
        return np.inf, -np.inf
    return float(known_bounds[0]), float(known_bounds[1])


@njit_inline
def minmax_affine(lo: float, hi: float) -> tuple[float, float]:
    """(shift, scale) with normalize(q) = (q - shift) * scale; the identity while max <= min.

    Selection computes this once per descent instead of dividing for every child.
    """
    if hi > lo:
        return lo, 1.0 / (hi - lo)
    return 0.0, 1.0


@njit_inline
def minmax_normalize(q: float, lo: float, hi: float) -> float:
    """(q - min) / (max - min), or q unchanged while max <= min (pc2 `MinMaxStats.normalize`)."""
    shift, scale = minmax_affine(lo, hi)
    return (q - shift) * scale


@njit_inline
def minmax_update(stats: np.ndarray, b: int, q: float) -> None:
    """Widen tree b's (min, max) in `stats` [B, 2] to include q."""
    if q < stats[b, 0]:
        stats[b, 0] = q
    if q > stats[b, 1]:
        stats[b, 1] = q
