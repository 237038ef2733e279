"""CMA-ES over whole action sequences, by the `cma` library, one evolution strategy per state.

Each start state's plan is a point x in R^{H * D} of normalised coordinates, the action being
a = center + half_width * clip(x, -1, 1). The library keeps a full covariance C, a step size
sigma and the evolution paths; per generation it samples x_i ~ m + sigma N(0, C), and after the
N samples are scored it moves m to the weighted mean of the best mu of them and updates C by
the rank-1 (path) and rank-mu (selected steps) terms and sigma by its path length. All B
strategies sample before one batched roll of the model scores every sample of every state.

The library's samples come from the planner's numpy Generator (its `randn` option), so a seed
fixes the plan. A strategy that meets one of the library's stop tests (e.g. its samples' J
agree to 1e-11) stops sampling and keeps its mean.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import cma
import numpy as np

from muzero.planning.mppi import require_box
from muzero.planning.protocol import (
    Model,
    Plan,
    PlanningError,
    batch_size,
    check_common,
    check_warm_start,
    sequence_returns,
)


@dataclass(frozen=True)
class CMAESSettings:
    """CMA-ES's budget (up to J generations of N sequences of H steps) and first step size."""

    horizon: int = 15
    num_samples: int = 32  # the population size lambda
    iterations: int = 10  # J, generations
    init_sigma: float = 0.5  # sigma_0 in normalised coordinates: a fraction of the half-width
    discount: float = 1.0
    use_value: bool = True  # add discount^H V(s_H) where the model has a value

    def __post_init__(self) -> None:
        check_common(self.horizon, self.num_samples, self.discount, "cmaes")
        if self.num_samples < 2:
            raise PlanningError(f"cmaes: a population of at least 2, got {self.num_samples}")
        if self.iterations < 1:
            raise PlanningError(f"cmaes: at least 1 generation, got {self.iterations}")
        if self.init_sigma <= 0:
            raise PlanningError(f"cmaes: init_sigma must be > 0, got {self.init_sigma}")


def library_options(num_samples: int, rng: np.random.Generator) -> dict:
    """The `cma` options the planner runs with: population N, samples from `rng`, no output."""
    return {
        "popsize": num_samples,
        "randn": lambda lam, n: rng.standard_normal((lam, n)),
        "seed": np.nan,  # the library seeds only its own default sampler
        "verbose": -9,
        "verb_log": 0,  # no outcmaes/ files
        "verb_disp": 0,
    }


def plan_cmaes(
    model: Model,
    states: Any,
    settings: CMAESSettings,
    rng: np.random.Generator,
    warm_start: Plan | None = None,
    legal_mask: np.ndarray | None = None,
) -> Plan:
    """CMA-ES from each of B states [B, ...]: each strategy's final mean as the plan [B, H, D],
    starting from the warm start's actions or the box's center."""
    space = require_box(model, "cmaes")
    if legal_mask is not None:
        raise PlanningError("cmaes: a legal mask is for discrete actions; this model has a box")
    b, horizon, dim = batch_size(states), settings.horizon, space.dim
    check_warm_start(warm_start, space, b, horizon)
    x0 = np.zeros((b, horizon * dim))
    if warm_start is not None:
        x0 = ((np.asarray(warm_start.actions) - space.center) / space.half_width).reshape(b, -1)
    options = library_options(settings.num_samples, rng)
    strategies = [cma.CMAEvolutionStrategy(x0[i], settings.init_sigma, options) for i in range(b)]
    best = np.full(b, -np.inf)
    evaluations = 0
    for _ in range(settings.iterations):
        active = [i for i in range(b) if not strategies[i].stop()]
        if not active:
            break
        x = np.stack([np.asarray(strategies[i].ask()) for i in active])  # [B', N, H * D]
        actions = space.center + space.half_width * np.clip(
            x.reshape(len(active), settings.num_samples, horizon, dim), -1.0, 1.0
        )
        subset = states if len(active) == b else states[active]
        returns, steps = sequence_returns(
            model, subset, actions, settings.discount, settings.use_value
        )
        evaluations += steps
        for row, i in enumerate(active):
            strategies[i].tell(list(x[row]), list(-returns[row]))  # the library minimises
            best[i] = max(best[i], returns[row].max())
    means = np.stack([es.mean for es in strategies]).reshape(b, horizon, dim)
    stds = np.stack([es.stds for es in strategies]).reshape(b, horizon, dim)
    plan = space.center + space.half_width * np.clip(means, -1.0, 1.0)
    return Plan(plan, best, evaluations, spread=stds * space.half_width)
