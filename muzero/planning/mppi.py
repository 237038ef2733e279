"""MPPI (model predictive path integral control): a return-weighted average of perturbed plans.

Around the current plan u [B, H, D], N sequences a_i = clip(u + eps_i, low, high) with
eps_i ~ N(0, sigma^2) are scored, weighted by

    w_i = exp((J_i - max_j J_j) / lambda) / sum_k exp((J_k - max_j J_j) / lambda)

and the plan becomes sum_i w_i a_i. A small temperature lambda trusts the best samples (lambda -> 0
picks the best one), a large one averages them all. Continuous actions only: an average of
discrete actions is no action.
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
    check_warm_start,
    sequence_returns,
)


@dataclass(frozen=True)
class MPPISettings:
    """MPPI's budget (J iterations of N sequences of H steps), temperature and noise scale."""

    horizon: int = 15
    num_samples: int = 500
    iterations: int = 1
    temperature: float = 1.0  # lambda, in units of J
    noise_std: float = 0.5  # sigma, as a fraction of the box's half-width per dimension
    discount: float = 1.0
    use_value: bool = True  # add discount^H V(s_H) where the model has a value

    def __post_init__(self) -> None:
        check_common(self.horizon, self.num_samples, self.discount, "mppi")
        if self.iterations < 1:
            raise PlanningError(f"mppi: at least 1 iteration, got {self.iterations}")
        if self.temperature <= 0 or self.noise_std <= 0:
            raise PlanningError(
                f"mppi: temperature and noise_std must be > 0, got {self.temperature}, "
                f"{self.noise_std}"
            )


def path_integral_weights(returns: np.ndarray, temperature: float) -> np.ndarray:
    """exp((J - max J) / lambda), normalised over N: returns [B, N] -> weights [B, N]."""
    w = np.exp((returns - returns.max(axis=1, keepdims=True)) / temperature)
    return w / w.sum(axis=1, keepdims=True)


def require_box(model: Model, planner: str) -> BoxSpace:
    """The model's action box; a discrete model gets one line naming what can serve it."""
    space = model.action_space
    if not isinstance(space, BoxSpace):
        raise PlanningError(
            f"{planner} plans over a continuous action box, but this model has "
            f"{space.num_actions} discrete actions: use cem or random_shooting"
        )
    return space


def plan_mppi(
    model: Model,
    states: Any,
    settings: MPPISettings,
    rng: np.random.Generator,
    warm_start: Plan | None = None,
    legal_mask: np.ndarray | None = None,
) -> Plan:
    """MPPI from each of B states [B, ...]: the weighted plan [B, H, D], starting from the warm
    start's actions or the box's center."""
    space = require_box(model, "mppi")
    if legal_mask is not None:
        raise PlanningError("mppi: a legal mask is for discrete actions; this model has a box")
    b, horizon = batch_size(states), settings.horizon
    check_warm_start(warm_start, space, b, horizon)
    if warm_start is not None:
        plan = np.array(warm_start.actions, dtype=np.float64)
    else:
        plan = np.broadcast_to(space.center, (b, horizon, space.dim)).copy()
    sigma = settings.noise_std * space.half_width
    best = np.full(b, -np.inf)
    evaluations = 0
    for _ in range(settings.iterations):
        eps = rng.standard_normal((b, settings.num_samples, horizon, space.dim)) * sigma
        samples = np.clip(plan[:, None] + eps, space.low, space.high)
        returns, steps = sequence_returns(
            model, states, samples, settings.discount, settings.use_value
        )
        evaluations += steps
        best = np.maximum(best, returns.max(axis=1))
        weights = path_integral_weights(returns, settings.temperature)
        # A convex combination stays in the box; the clip only removes rounding.
        plan = np.clip(np.einsum("bn,bnhd->bhd", weights, samples), space.low, space.high)
    return Plan(plan, best, evaluations)
