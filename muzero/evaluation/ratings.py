"""Ratings from game results: the Bradley-Terry model fitted by maximum likelihood, on Elo's scale.

P(i beats j) = sigmoid(theta_i - theta_j); a draw counts as half a win for each side. Elo points
are theta * 400 / ln 10, so 400 points of difference mean odds of 10 to 1. One player (the
anchor, e.g. `random`) is fixed at 0. A weak Gaussian prior on every other rating keeps ratings
finite when a player won (or lost) every game it played; its strength is `prior_games`
virtual games' worth of curvature, small next to real results.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

ELO_PER_NAT = 400.0 / math.log(10.0)


@dataclass(frozen=True)
class PairResult:
    """Games between two players: wins of each and draws."""

    first: str
    second: str
    first_wins: int
    draws: int
    second_wins: int

    @property
    def games(self) -> int:
        """Games played between the two."""
        return self.first_wins + self.draws + self.second_wins


@dataclass
class Ratings:
    """Fitted Elo ratings and their standard errors (0 for the anchor)."""

    players: list[str]
    elo: np.ndarray  # [P]
    stderr: np.ndarray  # [P], from the inverse Hessian of the log posterior
    anchor: str

    def as_dict(self) -> dict[str, tuple[float, float]]:
        """{player: (elo, stderr)}."""
        return {
            p: (float(e), float(s))
            for p, e, s in zip(self.players, self.elo, self.stderr, strict=True)
        }


def _sigmoid(x: np.ndarray) -> np.ndarray:
    return 0.5 * (1.0 + np.tanh(0.5 * x))


def fit_bradley_terry(
    results: Sequence[PairResult],
    anchor: str,
    players: Sequence[str] | None = None,
    prior_games: float = 0.1,
    max_iterations: int = 100,
) -> Ratings:
    """Maximum-likelihood (with a weak prior) Bradley-Terry ratings with `anchor` at 0."""
    names = list(players) if players is not None else []
    for r in results:
        for p in (r.first, r.second):
            if p not in names:
                names.append(p)
    if anchor not in names:
        raise ValueError(f"anchor {anchor!r} played no games and is not among the players")
    index = {p: i for i, p in enumerate(names)}
    n = len(names)
    games = np.zeros((n, n))
    score = np.zeros((n, n))  # score[i, j]: points i took from j
    for r in results:
        i, j = index[r.first], index[r.second]
        games[i, j] += r.games
        games[j, i] += r.games
        score[i, j] += r.first_wins + 0.5 * r.draws
        score[j, i] += r.second_wins + 0.5 * r.draws
    free = np.array([p != anchor for p in names])
    # The prior's curvature: prior_games games at even odds (p(1-p) = 1/4 each).
    ridge = prior_games * 0.25
    theta = np.zeros(n)
    for _ in range(max_iterations):
        p = _sigmoid(theta[:, None] - theta[None, :])
        grad = (score - games * p).sum(1) - ridge * theta
        w = games * p * (1 - p)
        hess = w - np.diag(w.sum(1) + ridge)
        step = np.linalg.solve(hess[np.ix_(free, free)], grad[free])
        theta[free] -= step
        if np.abs(step).max() < 1e-10:
            break
    p = _sigmoid(theta[:, None] - theta[None, :])
    w = games * p * (1 - p)
    hess = w - np.diag(w.sum(1) + ridge)
    stderr = np.zeros(n)
    stderr[free] = np.sqrt(np.diag(np.linalg.inv(-hess[np.ix_(free, free)])))
    return Ratings(names, theta * ELO_PER_NAT, stderr * ELO_PER_NAT, anchor)


def expected_score(elo_a: float, elo_b: float) -> float:
    """Elo's expected score of a against b: 1 / (1 + 10^((b - a) / 400))."""
    return 1.0 / (1.0 + 10.0 ** ((elo_b - elo_a) / 400.0))
