"""The cross-entropy method: refit a sampling distribution over sequences to its best samples.

Continuous actions: a diagonal Gaussian over sequences, mean mu and standard deviation sigma per
step and action dimension [B, H, D]. Each of J iterations samples N sequences
a = clip(mu + sigma * eps, low, high) with eps ~ N(0, I), scores them, keeps the K elites of
highest J and refits to them with population statistics:

    mu' = mean(elites),  sigma' = std(elites),
    mu <- alpha mu + (1 - alpha) mu',  sigma <- max(alpha sigma + (1 - alpha) sigma', floor).

The plan is the final mean. Discrete actions: a categorical per step [B, H, A] refit to the
elites' action frequencies (with the same smoothing alpha and a floor on each probability), the
first step restricted to the legal mask; the plan is each step's most probable action.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from muzero.planning.protocol import (
    BoxSpace,
    Model,
    Plan,
    PlanningError,
    batch_size,
    check_common,
    check_legal_mask,
    check_warm_start,
    sequence_returns,
)


@dataclass(frozen=True)
class CEMSettings:
    """CEM's budget (J iterations of N sequences of H steps) and its distribution's settings.

    Standard deviations are fractions of the box's half-width (high - low) / 2, per dimension.
    """

    horizon: int = 15
    num_samples: int = 500
    num_elites: int = 50  # K
    iterations: int = 5  # J
    init_std: float = 0.5  # sigma at the start of every plan
    min_std: float = 0.05  # the floor under sigma after every refit
    smoothing: float = 0.0  # alpha: the share of the old distribution kept at each refit
    min_prob: float = 0.01  # discrete: the floor under every probability after a refit
    discount: float = 1.0
    use_value: bool = True  # add discount^H V(s_H) where the model has a value

    def __post_init__(self) -> None:
        check_common(self.horizon, self.num_samples, self.discount, "cem")
        if not 1 <= self.num_elites <= self.num_samples:
            raise PlanningError(
                f"cem: the number of elites must lie in 1..num_samples = {self.num_samples}, "
                f"got {self.num_elites}"
            )
        if self.iterations < 1:
            raise PlanningError(f"cem: at least 1 iteration, got {self.iterations}")
        if self.init_std <= 0 or self.min_std < 0:
            raise PlanningError(
                f"cem: init_std must be > 0 and min_std >= 0, got {self.init_std}, {self.min_std}"
            )
        if not 0.0 <= self.smoothing < 1.0:
            raise PlanningError(f"cem: smoothing must lie in [0, 1), got {self.smoothing}")
        if not 0.0 <= self.min_prob < 1.0:
            raise PlanningError(f"cem: min_prob must lie in [0, 1), got {self.min_prob}")


@dataclass
class CEMIteration:
    """One iteration's outcome: the refit mean and std [B, H, D], the samples [B, N, H, D], their
    J [B, N], the elites' indices [B, K] (best first) and the model steps taken."""

    mean: np.ndarray
    std: np.ndarray
    samples: np.ndarray
    returns: np.ndarray
    elites: np.ndarray
    evaluations: int


def top_k(returns: np.ndarray, k: int) -> np.ndarray:
    """Indices [B, K] of the K highest of returns [B, N], highest first (ties: lower index)."""
    return np.argsort(-returns, axis=1, kind="stable")[:, :k]


def cem_iteration(
    model: Model,
    states: Any,
    mean: np.ndarray,
    std: np.ndarray,
    noise: np.ndarray,
    settings: CEMSettings,
) -> CEMIteration:
    """Sample clip(mean + std * noise) (mean, std [B, H, D], noise [B, N, H, D]), score, refit."""
    space = model.action_space
    samples = np.clip(mean[:, None] + std[:, None] * noise, space.low, space.high)
    returns, evaluations = sequence_returns(
        model, states, samples, settings.discount, settings.use_value
    )
    elites = top_k(returns, settings.num_elites)
    chosen = np.take_along_axis(samples, elites[:, :, None, None], axis=1)
    alpha = settings.smoothing
    # Means of points in the box stay in it; the clip only removes rounding.
    new_mean = np.clip(alpha * mean + (1 - alpha) * chosen.mean(axis=1), space.low, space.high)
    new_std = alpha * std + (1 - alpha) * chosen.std(axis=1)
    new_std = np.maximum(new_std, settings.min_std * space.half_width)
    return CEMIteration(new_mean, new_std, samples, returns, elites, evaluations)


def sample_categorical(probs: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """n draws from each step's categorical probs [B, H, A]: [B, n, H] ints."""
    cdf = np.cumsum(probs, axis=-1)
    u = rng.random((probs.shape[0], n, probs.shape[1], 1)) * cdf[:, None, :, -1:]
    return np.minimum((u >= cdf[:, None]).sum(axis=-1), probs.shape[-1] - 1)


def _floor_and_mask(probs: np.ndarray, mask: np.ndarray, min_prob: float) -> np.ndarray:
    """Floor every probability of [B, H, A], zero the first step's illegal actions, renormalise."""
    probs = np.maximum(probs, min_prob)
    probs[:, 0] *= mask
    return probs / probs.sum(axis=-1, keepdims=True)


def _plan_discrete(model, states, settings, rng, warm_start, legal_mask) -> Plan:
    b, horizon = batch_size(states), settings.horizon
    num_actions = model.action_space.num_actions
    mask = check_legal_mask(legal_mask, b, num_actions)
    if warm_start is not None and warm_start.probs is not None:
        probs = np.array(warm_start.probs, dtype=np.float64)
    else:
        probs = np.full((b, horizon, num_actions), 1.0 / num_actions)
    probs = _floor_and_mask(probs, mask, 0.0)
    best = np.full(b, -np.inf)
    evaluations = 0
    alpha = settings.smoothing
    for _ in range(settings.iterations):
        samples = sample_categorical(probs, settings.num_samples, rng)
        returns, steps = sequence_returns(
            model, states, samples, settings.discount, settings.use_value
        )
        evaluations += steps
        best = np.maximum(best, returns.max(axis=1))
        chosen = np.take_along_axis(samples, top_k(returns, settings.num_elites)[:, :, None], 1)
        freq = (chosen[..., None] == np.arange(num_actions)).mean(axis=1)
        probs = _floor_and_mask(alpha * probs + (1 - alpha) * freq, mask, settings.min_prob)
    return Plan(np.argmax(probs, axis=-1), best, evaluations, probs=probs)


def plan_cem(
    model: Model,
    states: Any,
    settings: CEMSettings,
    rng: np.random.Generator,
    warm_start: Plan | None = None,
    legal_mask: np.ndarray | None = None,
) -> Plan:
    """CEM from each of B states [B, ...]: the final mean [B, H, D] (or modes [B, H]) as plan.

    A warm start's actions are the first mean (discrete: its probs the first categorical);
    `legal_mask` [B, A] restricts a discrete plan's first action.
    """
    space = model.action_space
    b, horizon = batch_size(states), settings.horizon
    check_warm_start(warm_start, space, b, horizon)
    if not isinstance(space, BoxSpace):
        return _plan_discrete(model, states, settings, rng, warm_start, legal_mask)
    if warm_start is not None:
        mean = np.array(warm_start.actions, dtype=np.float64)
    else:
        mean = np.broadcast_to(space.center, (b, horizon, space.dim)).copy()
    std = np.broadcast_to(settings.init_std * space.half_width, mean.shape).copy()
    best = np.full(b, -np.inf)
    evaluations = 0
    for _ in range(settings.iterations):
        noise = rng.standard_normal((b, settings.num_samples, horizon, space.dim))
        step = cem_iteration(model, states, mean, std, noise, settings)
        mean, std = step.mean, step.std
        best = np.maximum(best, step.returns.max(axis=1))
        evaluations += step.evaluations
    return Plan(mean, best, evaluations, spread=std)
