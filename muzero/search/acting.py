"""Turning root visit counts into a policy target and an action (FIDELITY 3.12, 3.13)."""

from __future__ import annotations

import numpy as np


def visit_policy(visit_counts: np.ndarray) -> np.ndarray:
    """pi(a) = N(a) / sum_b N(b), no temperature (3.12). [B, A] int -> [B, A] float32."""
    counts = visit_counts.astype(np.float64)
    return (counts / counts.sum(axis=1, keepdims=True)).astype(np.float32)


def temperatures(temperature: float | np.ndarray, batch: int) -> np.ndarray:
    """The acting temperature of each root as [B] float64; 0 is greedy, negative is an error."""
    temps = np.broadcast_to(np.asarray(temperature, dtype=np.float64), (batch,))
    if not np.all(temps >= 0.0):  # also rejects NaN
        raise ValueError(f"temperature must be >= 0, got {temperature!r}")
    return temps


def sample_action(
    visit_counts: np.ndarray, temperature: float | np.ndarray, rng: np.random.Generator
) -> np.ndarray:
    """Sample a ~ N(a)^(1/T) per root; T = 0 takes argmax N, ties to the lowest index. [B] int64."""
    batch = visit_counts.shape[0]
    temps = temperatures(temperature, batch)
    action = np.argmax(visit_counts, axis=1).astype(np.int64)
    sampled = temps > 0.0
    if sampled.any():
        counts = visit_counts[sampled].astype(np.float64)
        # N^(1/T) through logs: 1/T can be large enough to overflow the power form.
        with np.errstate(divide="ignore"):
            logits = np.log(counts) / temps[sampled, None]
        weights = np.exp(logits - logits.max(axis=1, keepdims=True))
        cdf = np.cumsum(weights, axis=1)
        u = rng.random(counts.shape[0]) * cdf[:, -1]
        # First index whose cdf passes u: zero-weight actions never win because their cdf is flat.
        action[sampled] = np.argmax(cdf > u[:, None], axis=1)
    return action
