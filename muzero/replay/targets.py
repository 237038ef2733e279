"""Value and reward targets of one game (FIDELITY 4.2, 4.3, 4.8).

Storage convention: `rewards[t]` is u_{t+1}, the reward the mover received right after action t.
Two-player zero-sum games flip the sign at every ply, so the per-ply discount is -gamma (the
mctx convention, FIDELITY 3.8): values are always from the side to move.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def ply_discount(discount: float, two_player: bool) -> float:
    """The factor from one position's value to the previous one's: -gamma in two-player games."""
    return -discount if two_player else discount


@dataclass
class NStepWindows:
    """Every position's n-step window of one game of T steps, split at its bootstrap:
    z_t = reward_sum[t] + bootstrap_discount[t] * nu[bootstrap_index[t]]."""

    reward_sum: np.ndarray  # [T] float64: sum_{i<steps} d^i u_{t+1+i}
    bootstrap_index: np.ndarray  # [T] int64: the step j whose value closes the window
    bootstrap_discount: np.ndarray  # [T] float64: d^(j-t), 0 where no bootstrap (past the end)

    def close(self, values: np.ndarray) -> np.ndarray:
        """z [T] float32 with each window closed by values [T] of the same game."""
        bootstrap = np.asarray(values, dtype=np.float64)[self.bootstrap_index]
        return (self.reward_sum + self.bootstrap_discount * bootstrap).astype(np.float32)


def n_step_windows(
    rewards: np.ndarray,
    td_steps: int,
    discount: float,
    terminated: bool = True,
    explored: np.ndarray | None = None,
) -> NStepWindows:
    """The n-step windows of one game with rewards [T] (see `n_step_values` for the rules).

    Keeping the reward sum apart from the bootstrap lets the learner close each window with a
    value it computes itself (`replay.value_bootstrap = "target"`, FIDELITY 5.2).
    """
    rewards = np.asarray(rewards, dtype=np.float64)
    length = len(rewards)
    n = length if td_steps <= 0 else td_steps
    # returns[t] = sum_{i >= 0} d^i u_{t+1+i}: discounted rewards from t to the end of the game.
    returns = np.zeros(length + 1)
    for t in range(length - 1, -1, -1):
        returns[t] = rewards[t] + discount * returns[t + 1]
    t = np.arange(length)
    # how many rewards the window covers
    steps = np.minimum(n, length - t) if terminated else np.minimum(n, length - 1 - t)
    end = t + steps
    if explored is not None and np.any(explored):
        # next_explored[t]: the first exploratory step j >= t (length if none).
        marks = np.where(np.asarray(explored, bool), t, length)
        next_explored = np.minimum.accumulate(marks[::-1])[::-1]
        end = np.minimum(end, next_explored)
        steps = end - t
    dn = discount ** steps.astype(np.float64)
    # A terminated game's window that reaches its end closes on the absorbing state's 0.
    has_bootstrap = end < length
    return NStepWindows(
        reward_sum=returns[t] - dn * returns[end],
        bootstrap_index=np.minimum(end, length - 1).astype(np.int64),
        bootstrap_discount=np.where(has_bootstrap, dn, 0.0),
    )


def n_step_values(
    rewards: np.ndarray,
    root_values: np.ndarray,
    td_steps: int,
    discount: float,
    terminated: bool = True,
    explored: np.ndarray | None = None,
) -> np.ndarray:
    """z_t = sum_{i<n} d^i u_{t+1+i} + d^n nu_{t+n} for every t of one game [T] -> [T].

    nu [T] is `root_values`: the stored search values, or f's values before the search
    (`replay.value_bootstrap = "network"`). `discount` is the per-ply factor d (use
    `ply_discount`). td_steps = 0 means Monte Carlo (n = infinity). Past the end of a terminated
    game the bootstrap term is 0 (absorbing states); for a cut (truncated) game the bootstrap
    falls back to the last stored value nu_{T-1}.

    `explored` [T] marks moves that were random exploration, not the search's choice. A window
    stops at the first such move j >= t and bootstraps from the value there, nu_j, which
    does not depend on the move taken (Watkins' Q(lambda) cuts its traces at exploratory actions
    for the same reason): z_t = sum_{i<j-t} d^i u_{t+1+i} + d^(j-t) nu_j, so z_t = nu_t at j = t.
    """
    return n_step_windows(rewards, td_steps, discount, terminated, explored).close(root_values)


def reward_targets(rewards: np.ndarray) -> np.ndarray:
    """u_t aligned as pc2 (FIDELITY 4.3): [T] rewards -> [T+1] targets, u_0 = 0, u_t = rewards[t-1].

    Index T is the first absorbing state, whose target is the last real reward.
    """
    rewards = np.asarray(rewards, dtype=np.float32)
    return np.concatenate([np.zeros(1, np.float32), rewards])
