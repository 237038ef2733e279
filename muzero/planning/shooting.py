"""Random shooting: score N uniformly sampled action sequences, keep the best one.

Continuous actions are i.i.d. uniform in the box; discrete ones uniform over the legal actions at
the first step and over all actions below it (as the tree search treats the steps below its root).
With a warm start, the shifted previous plan is candidate 0, so a re-plan never scores worse
than the plan it had (on a deterministic model).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from muzero.planning.protocol import (
    BoxSpace,
    Model,
    Plan,
    batch_size,
    check_common,
    check_legal_mask,
    check_warm_start,
    sequence_returns,
)


@dataclass(frozen=True)
class ShootingSettings:
    """Random shooting's budget: N sequences of H steps, one roll (B * N * H model steps)."""

    horizon: int = 15
    num_samples: int = 500
    discount: float = 1.0
    use_value: bool = True  # add discount^H V(s_H) where the model has a value

    def __post_init__(self) -> None:
        check_common(self.horizon, self.num_samples, self.discount, "random_shooting")


def uniform_box_sequences(
    space: BoxSpace, b: int, n: int, horizon: int, rng: np.random.Generator
) -> np.ndarray:
    """N sequences per start state, i.i.d. uniform in the box: [B, N, H, D]."""
    return rng.uniform(space.low, space.high, size=(b, n, horizon, space.dim))


def uniform_legal_actions(mask: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """n actions per row of a legal mask [B, A], uniform over its legal actions: [B, n] ints."""
    counts = mask.sum(axis=1)
    # A stable sort puts each row's legal actions first, in order; pick one of the first counts.
    legal_first = np.argsort(~mask, axis=1, kind="stable")
    picks = np.floor(rng.random((len(mask), n)) * counts[:, None]).astype(np.int64)
    return np.take_along_axis(legal_first, picks, axis=1)


def uniform_discrete_sequences(
    mask: np.ndarray, n: int, horizon: int, rng: np.random.Generator
) -> np.ndarray:
    """N sequences per start state: step 0 uniform over the legal mask [B, A], later steps over
    all A actions: [B, N, H] ints."""
    b, num_actions = mask.shape
    actions = rng.integers(0, num_actions, size=(b, n, horizon))
    actions[:, :, 0] = uniform_legal_actions(mask, n, rng)
    return actions


def plan_random_shooting(
    model: Model,
    states: Any,
    settings: ShootingSettings,
    rng: np.random.Generator,
    warm_start: Plan | None = None,
    legal_mask: np.ndarray | None = None,
) -> Plan:
    """The best of N uniform sequences from each of B states [B, ...]; `legal_mask` [B, A]."""
    space = model.action_space
    b, n, horizon = batch_size(states), settings.num_samples, settings.horizon
    check_warm_start(warm_start, space, b, horizon)
    if isinstance(space, BoxSpace):
        actions = uniform_box_sequences(space, b, n, horizon, rng)
        if warm_start is not None:
            actions[:, 0] = warm_start.actions
    else:
        mask = check_legal_mask(legal_mask, b, space.num_actions)
        actions = uniform_discrete_sequences(mask, n, horizon, rng)
        if warm_start is not None:
            warm = np.asarray(warm_start.actions, dtype=np.int64)
            # Keep the shifted plan where its first action is still legal.
            keep = mask[np.arange(b), warm[:, 0]]
            actions[keep, 0] = warm[keep]
    returns, evaluations = sequence_returns(
        model, states, actions, settings.discount, settings.use_value
    )
    best = np.argmax(returns, axis=1)
    rows = np.arange(b)
    return Plan(actions[rows, best], returns[rows, best], evaluations)
