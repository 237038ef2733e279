"""Model predictive control: plan H steps, execute the first action, observe, re-plan.

Each decision warm-starts the planner from the previous plan shifted by one step (`Plan.shifted`),
so the search goes on where it stopped instead of starting from the box's center.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from muzero.planning.protocol import BoxSpace, Model, Plan, PlanningError

Observe = Callable[[Sequence[Any], np.ndarray], Any]


class MPC:
    """A receding-horizon controller over `model` for B environments at once.

    `planner` is a name of `muzero.planning.PLANNERS` or a plan function with their signature;
    `settings` its settings. A batch of another size than the last one starts afresh.
    """

    def __init__(
        self,
        model: Model,
        planner: str | Callable[..., Plan],
        settings: Any,
        rng: np.random.Generator,
    ) -> None:
        """Control with `planner` over `model`, drawing samples from `rng`."""
        if isinstance(planner, str):
            from muzero.planning import get_planner

            entry = get_planner(planner)
            if not isinstance(model.action_space, BoxSpace) and not entry.discrete:
                raise PlanningError(
                    f"{planner} plans over a continuous action box, but this model has "
                    f"{model.action_space.num_actions} discrete actions: use cem or "
                    f"random_shooting"
                )
            planner = entry.plan
        self.model = model
        self.plan_fn = planner
        self.settings = settings
        self.rng = rng
        self.last_plan: Plan | None = None
        self.evaluations = 0  # model steps over every decision so far
        self._warm: Plan | None = None

    def reset(self, done: np.ndarray | None = None) -> None:
        """Forget the warm start of every environment, or of those where done [B] is True."""
        if done is None or self._warm is None:
            self._warm = None
            return
        done = np.asarray(done, dtype=bool)
        space = self.model.action_space
        if isinstance(space, BoxSpace):
            self._warm.actions[done] = space.center
        else:
            self._warm.actions[done] = 0
            if self._warm.probs is not None:
                self._warm.probs[done] = 1.0 / space.num_actions

    def act(self, states: Any, legal_mask: np.ndarray | None = None) -> np.ndarray:
        """Plan from states [B, ...] and return the first actions: [B, D] (box) or [B] ints."""
        warm = self._warm
        if warm is not None and len(warm.actions) != len(states):
            warm = None
        plan = self.plan_fn(
            self.model, states, self.settings, self.rng, warm_start=warm, legal_mask=legal_mask
        )
        self.last_plan = plan
        self.evaluations += plan.evaluations
        self._warm = plan.shifted()
        return plan.first_action()


@dataclass
class Episodes:
    """B episodes under MPC: returns [B], lengths [B] and the model steps spent planning."""

    returns: np.ndarray
    lengths: np.ndarray
    evaluations: int


def run_episodes(
    controller: MPC,
    envs: Sequence[Any],
    observe: Observe,
    seeds: Sequence[int] | None = None,
    max_steps: int | None = None,
) -> Episodes:
    """One episode in each of B gymnasium environments, in lockstep, acting by `controller`.

    `observe(envs, observations [B, ...])` gives the model's states [B, ...] (for a simulator the
    environments' true states, for a learned model h of the observations). An ended episode's
    environment is planned for but no longer stepped until every episode has ended.
    """
    b = len(envs)
    observations = [
        env.reset(seed=None if seeds is None else int(seeds[i]))[0] for i, env in enumerate(envs)
    ]
    controller.reset()
    start = controller.evaluations
    returns = np.zeros(b)
    lengths = np.zeros(b, dtype=np.int64)
    running = np.ones(b, dtype=bool)
    box = isinstance(controller.model.action_space, BoxSpace)
    while running.any() and (max_steps is None or lengths.max() < max_steps):
        actions = controller.act(observe(envs, np.stack(observations)))
        for i in np.flatnonzero(running):
            env = envs[i]
            action = actions[i].astype(env.action_space.dtype) if box else int(actions[i])
            observations[i], reward, terminated, truncated, _ = env.step(action)
            returns[i] += reward
            lengths[i] += 1
            running[i] = not (terminated or truncated)
    return Episodes(returns, lengths, controller.evaluations - start)
