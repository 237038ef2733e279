"""The planning problem: action spaces, the model protocol, the objective and the plan.

From B start states s_0, a planner looks for actions a_0..a_{H-1} that maximise

    J = sum_{t<H} gamma^t r_t + gamma^H V(s_H),

where (s_{t+1}, r_t) = model.step(s_t, a_t) and V is the model's optional terminal value. Every
planner scores N candidate sequences per start state in one batched roll of the model: the B
start states are repeated N times, so the model sees M = B * N states per step.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any, Protocol, runtime_checkable

import numpy as np


class PlanningError(ValueError):
    """A planning problem a planner cannot serve, or settings that make no plan."""


@dataclass(frozen=True, eq=False)  # arrays do not compare to one bool
class BoxSpace:
    """Continuous actions: vectors a with low <= a <= high elementwise, `low`, `high` [D]."""

    low: np.ndarray
    high: np.ndarray

    def __post_init__(self) -> None:
        low = np.atleast_1d(np.asarray(self.low, dtype=np.float64))
        high = np.atleast_1d(np.asarray(self.high, dtype=np.float64))
        if low.shape != high.shape or low.ndim != 1:
            raise PlanningError(
                f"a box needs low and high of one shape [D], got {low.shape}, {high.shape}"
            )
        if not (np.isfinite(low).all() and np.isfinite(high).all() and (low < high).all()):
            raise PlanningError(f"a box needs finite low < high, got low {low}, high {high}")
        object.__setattr__(self, "low", low)
        object.__setattr__(self, "high", high)

    @property
    def dim(self) -> int:
        """D, the number of action dimensions."""
        return len(self.low)

    @property
    def center(self) -> np.ndarray:
        """(low + high) / 2 [D]: the plan before anything is known."""
        return (self.low + self.high) / 2

    @property
    def half_width(self) -> np.ndarray:
        """(high - low) / 2 [D]: the unit of the planners' standard deviations."""
        return (self.high - self.low) / 2

    def check(self, actions: np.ndarray, what: str = "action") -> None:
        """Raise PlanningError naming the first of `actions` [..., D] that lies outside the box."""
        actions = np.asarray(actions)
        if actions.shape[-1:] != (self.dim,):
            raise PlanningError(
                f"{what}s of shape {actions.shape} do not fit a box of {self.dim} dimensions"
            )
        outside = (actions < self.low) | (actions > self.high) | np.isnan(actions)
        if outside.any():
            index = np.argwhere(outside)[0]
            d = int(index[-1])
            raise PlanningError(
                f"{what} {float(actions[tuple(index)]):g} outside the box "
                f"[{self.low[d]:g}, {self.high[d]:g}] (dimension {d})"
            )


@dataclass(frozen=True)
class DiscreteSpace:
    """Discrete actions 0..A-1; a legal mask [B, A] restricts the first action of a plan."""

    num_actions: int

    def __post_init__(self) -> None:
        if self.num_actions < 1:
            raise PlanningError(
                f"a discrete space needs at least one action, got {self.num_actions}"
            )


ActionSpace = BoxSpace | DiscreteSpace


@runtime_checkable
class Model(Protocol):
    """What a planner needs of a model: a batched step and the action space.

    A model may also define `value(states [M, ...]) -> [M]`, the terminal value V(s_H); the
    objective leaves it out where the model has none. States are whatever the model keeps (a
    numpy array of simulator states, a torch tensor of hidden states) with M along the first
    axis. A model whose episodes end keeps an ended state absorbing: reward 0 and value 0 from
    there on.
    """

    action_space: ActionSpace

    def step(self, states: Any, actions: np.ndarray) -> tuple[Any, np.ndarray]:
        """(states [M, ...], actions [M, D] float or [M] int) -> (next states, rewards [M])."""
        ...


def repeat_states(states: Any, n: int) -> Any:
    """Each of B states [B, ...] n times in a row: [B * n, ...], row b * n + i is state b.

    Works on numpy arrays and on torch tensors (anything with `repeat_interleave`).
    """
    if isinstance(states, np.ndarray):
        return np.repeat(states, n, axis=0)
    return states.repeat_interleave(n, dim=0)


def batch_size(states: Any) -> int:
    """B, the length of the first axis of a batch of states."""
    return int(states.shape[0])


def value_function(model: Model) -> Callable[[Any], np.ndarray] | None:
    """The model's terminal value V, or None where it has none."""
    value = getattr(model, "value", None)
    return value if callable(value) else None


def sequence_returns(
    model: Model, states: Any, actions: np.ndarray, discount: float, use_value: bool = True
) -> tuple[np.ndarray, int]:
    """J of N action sequences from each of B start states, and the model steps it took.

    states [B, ...]; actions [B, N, H, D] (box) or [B, N, H] (discrete) -> (J [B, N], B * N * H).
    J = sum_{t<H} discount^t r_t + discount^H V(s_H), the V term only with `use_value` and a
    model that has a value.
    """
    b, n, horizon = actions.shape[:3]
    flat = actions.reshape(b * n, horizon, *actions.shape[3:])
    s = repeat_states(states, n)
    total = np.zeros(b * n)
    weight = 1.0
    for t in range(horizon):
        s, reward = model.step(s, flat[:, t])
        total += weight * np.asarray(reward, dtype=np.float64)
        weight *= discount
    value = value_function(model) if use_value else None
    if value is not None:
        total += weight * np.asarray(value(s), dtype=np.float64)
    return total.reshape(b, n), b * n * horizon


def check_legal_mask(legal_mask: np.ndarray | None, b: int, num_actions: int) -> np.ndarray:
    """The root's legal mask as bool [B, A] (all legal when None); every row needs one action."""
    if legal_mask is None:
        return np.ones((b, num_actions), dtype=bool)
    mask = np.asarray(legal_mask, dtype=bool)
    if mask.shape != (b, num_actions):
        raise PlanningError(
            f"a legal mask must be [B, A] = [{b}, {num_actions}], got {list(mask.shape)}"
        )
    if not mask.any(axis=1).all():
        raise PlanningError(f"start state {int(np.argmin(mask.any(axis=1)))} has no legal action")
    return mask


@dataclass
class Plan:
    """A planner's answer for B start states.

    `actions` [B, H, D] in the box, or [B, H] ints; `best_return` [B], the best J among the
    sequences the planner scored; `evaluations`, the model steps it took (states stepped, summed
    over every roll); `spread` [B, H, D], the search distribution's final standard deviation
    where it has one; `probs` [B, H, A], discrete CEM's final categorical.
    """

    actions: np.ndarray
    best_return: np.ndarray
    evaluations: int
    spread: np.ndarray | None = None
    probs: np.ndarray | None = field(default=None, repr=False)

    def first_action(self) -> np.ndarray:
        """The action to execute now: [B, D] or [B]."""
        return self.actions[:, 0]

    def shifted(self) -> Plan:
        """The warm start for the next decision: every step moved one earlier, the last repeated.

        The same for discrete CEM's categorical [B, H, A]; `spread` is dropped, so a planner
        starts its own spread afresh.
        """
        actions = np.concatenate([self.actions[:, 1:], self.actions[:, -1:]], axis=1)
        probs = None
        if self.probs is not None:
            probs = np.concatenate([self.probs[:, 1:], self.probs[:, -1:]], axis=1)
        return replace(self, actions=actions, probs=probs, spread=None, evaluations=0)


def check_common(horizon: int, num_samples: int, discount: float, name: str) -> None:
    """The checks every planner's settings share: H >= 1, N >= 1, 0 < discount <= 1."""
    if horizon < 1:
        raise PlanningError(f"{name}: the horizon must be at least 1 step, got {horizon}")
    if num_samples < 1:
        raise PlanningError(f"{name}: the number of samples must be at least 1, got {num_samples}")
    if not 0.0 < discount <= 1.0:
        raise PlanningError(f"{name}: the discount must lie in (0, 1], got {discount}")


def check_warm_start(warm_start: Plan | None, space: ActionSpace, b: int, horizon: int) -> None:
    """A warm start must hold B plans of H steps inside the action space."""
    if warm_start is None:
        return
    actions = np.asarray(warm_start.actions)
    if actions.shape[:2] != (b, horizon):
        raise PlanningError(
            f"a warm start of shape {list(actions.shape)} does not fit B = {b} start states "
            f"and a horizon of {horizon}"
        )
    if isinstance(space, BoxSpace):
        space.check(actions, "warm-start action")
    elif actions.ndim != 2 or ((actions < 0) | (actions >= space.num_actions)).any():
        raise PlanningError(
            f"a warm start for {space.num_actions} discrete actions must be ints [B, H] in "
            f"0..{space.num_actions - 1}"
        )
