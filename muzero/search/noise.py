"""Root exploration noise: Dirichlet for PUCT (FIDELITY 3.9), Gumbel for Gumbel MuZero (G1)."""

from __future__ import annotations

import numpy as np


def dirichlet_over_legal(rng: np.random.Generator, legal: np.ndarray, alpha: float) -> np.ndarray:
    """One Dirichlet(alpha) draw per root over its legal actions, 0 elsewhere. [B, A] -> [B, A].

    Normalised Gamma(alpha) draws are Dirichlet(alpha); one vectorised draw serves every root even
    when the roots have different numbers of legal actions.
    """
    draws = np.where(legal, rng.standard_gamma(alpha, size=legal.shape), 0.0)
    total = draws.sum(axis=1, keepdims=True)
    # Tiny alphas can underflow every draw of a row to 0; fall back to uniform for that row.
    uniform = legal / legal.sum(axis=1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(total > 0.0, draws / total, uniform)


def add_dirichlet_noise(
    prior: np.ndarray, legal: np.ndarray, rng: np.random.Generator, alpha: float, fraction: float
) -> np.ndarray:
    """P <- (1 - fraction) P + fraction Dir(alpha) over the legal actions. [B, A] -> [B, A]."""
    return (1.0 - fraction) * prior + fraction * dirichlet_over_legal(rng, legal, alpha)


def gumbel_noise(rng: np.random.Generator, shape: tuple[int, int], scale: float) -> np.ndarray:
    """scale * g with g ~ Gumbel(0, 1) i.i.d. per action. -> [B, A] float64."""
    return scale * rng.gumbel(size=shape)
