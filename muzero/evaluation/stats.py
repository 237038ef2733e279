"""Confidence intervals for evaluation results: Wilson for win rates, bootstrap for returns."""

from __future__ import annotations

import math

import numpy as np

Z95 = 1.959963984540054  # the standard normal's 97.5% quantile


def wilson_interval(successes: float, trials: int, z: float = Z95) -> tuple[float, float]:
    """The Wilson score interval for a binomial proportion (default 95%); (0, 1) for no trials.

    Unlike the normal approximation it stays inside [0, 1] and is not empty at 0 or n successes
    (Wilson, 1927): p_hat and z give centre (p + z^2/2n) / (1 + z^2/n) and half-width
    z * sqrt(p(1-p)/n + z^2/4n^2) / (1 + z^2/n).
    """
    if trials <= 0:
        return 0.0, 1.0
    p = successes / trials
    denom = 1.0 + z * z / trials
    centre = (p + z * z / (2 * trials)) / denom
    half = z * math.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials)) / denom
    # At 0 or n successes the ends are exactly 0 or 1; rounding would leave 1e-18 there.
    lo = 0.0 if successes <= 0 else max(0.0, centre - half)
    hi = 1.0 if successes >= trials else min(1.0, centre + half)
    return lo, hi


def bootstrap_interval(
    values: np.ndarray,
    rng: np.random.Generator,
    num_resamples: int = 10_000,
    confidence: float = 0.95,
) -> tuple[float, float]:
    """The percentile bootstrap interval of the mean of `values` [N]."""
    values = np.asarray(values, dtype=np.float64)
    if values.size == 0:
        raise ValueError("no values to bootstrap")
    idx = rng.integers(0, values.size, size=(num_resamples, values.size))
    means = values[idx].mean(axis=1)
    tail = (1.0 - confidence) / 2
    lo, hi = np.quantile(means, [tail, 1.0 - tail])
    return float(lo), float(hi)


def return_summary(returns: np.ndarray, rng: np.random.Generator) -> dict[str, float]:
    """Mean, median, standard deviation, min, max and a 95% bootstrap interval of returns [N]."""
    r = np.asarray(returns, dtype=np.float64)
    lo, hi = bootstrap_interval(r, rng)
    return {
        "episodes": int(r.size),
        "mean": float(r.mean()),
        "median": float(np.median(r)),
        "std": float(r.std(ddof=1)) if r.size > 1 else 0.0,
        "min": float(r.min()),
        "max": float(r.max()),
        "ci95_low": lo,
        "ci95_high": hi,
    }
