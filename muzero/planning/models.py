"""The two kinds of model a planner plans over: a known simulator and a MuZero network's.

- `SimulatorModel`: a user's batched function (states [M, S], actions) -> (next states, rewards),
  with an optional value function.
- `GymnasiumModel`: a gymnasium environment whose state can be set (`env.unwrapped.state` for
  Pendulum, CartPole, MountainCar), stepped once per state: exact, and slow.
- `LearnedModel`: a checkpoint's h, g and f. States are hidden states (torch); a step is g and
  its reward head, the terminal value is f's value head.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch

import games
from muzero.checkpoint import CheckpointError, checkpoint_config, evaluation_state, load_checkpoint
from muzero.environment import build_network
from muzero.planning.protocol import ActionSpace, BoxSpace, DiscreteSpace, PlanningError

StepFunction = Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]


def _check_actions(space: ActionSpace, actions: np.ndarray) -> None:
    """Raise one line for actions [M, D] outside the box, or [M] outside 0..A-1."""
    if isinstance(space, BoxSpace):
        space.check(actions)
        return
    actions = np.asarray(actions)
    bad = (actions < 0) | (actions >= space.num_actions)
    if actions.ndim != 1 or bad.any():
        raise PlanningError(
            f"discrete actions must be ints [M] in 0..{space.num_actions - 1}, got shape "
            f"{list(actions.shape)}" + (f" and action {int(actions[bad][0])}" if bad.any() else "")
        )


class SimulatorModel:
    """A known simulator as a planning model: a batched step function and an optional value."""

    def __init__(
        self,
        step_fn: StepFunction,
        action_space: ActionSpace,
        value_fn: Callable[[np.ndarray], np.ndarray] | None = None,
    ) -> None:
        """`step_fn(states [M, S], actions [M, D] or [M]) -> (next states [M, S], rewards [M])`;
        `value_fn(states [M, S]) -> [M]`, the terminal value, where one is known."""
        self.action_space = action_space
        self._step = step_fn
        self._value = value_fn
        if value_fn is None:
            self.value = None

    def step(self, states: np.ndarray, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(states [M, S], actions [M, D] or [M]) -> (next states [M, S], rewards [M])."""
        _check_actions(self.action_space, actions)
        return self._step(states, actions)

    def value(self, states: np.ndarray) -> np.ndarray:
        """The terminal value V(s) [M] of states [M, S]."""
        return np.asarray(self._value(states))


def space_of(gym_space: Any) -> ActionSpace:
    """A gymnasium Box or Discrete action space as the planners' BoxSpace or DiscreteSpace."""
    import gymnasium

    if isinstance(gym_space, gymnasium.spaces.Box):
        return BoxSpace(gym_space.low.reshape(-1), gym_space.high.reshape(-1))
    if isinstance(gym_space, gymnasium.spaces.Discrete) and gym_space.start == 0:
        return DiscreteSpace(int(gym_space.n))
    raise PlanningError(f"no planner action space for the gymnasium space {gym_space}")


class GymnasiumModel:
    """A gymnasium environment whose state can be set, as a planning model.

    States are [M, S + 1]: the environment's state S, then 1.0 once its episode ended, from where
    the state is absorbing (reward 0). `get_state(env)` and `set_state(env, state)` default to
    `env.unwrapped.state`. `value_fn(states [M, S + 1]) -> [M]` is an optional terminal value.
    """

    def __init__(
        self,
        env: Any,
        get_state: Callable[[Any], np.ndarray] | None = None,
        set_state: Callable[[Any, np.ndarray], None] | None = None,
        value_fn: Callable[[np.ndarray], np.ndarray] | None = None,
    ) -> None:
        """Step `env` (a gymnasium.Env) from states set into it."""
        self.env = env
        self.action_space = space_of(env.action_space)
        self._get = get_state or (lambda e: np.asarray(e.unwrapped.state, dtype=np.float64))
        self._set = set_state or _set_unwrapped_state
        self._value = value_fn
        if value_fn is None:
            self.value = None

    def states_of(self, envs: list[Any]) -> np.ndarray:
        """The states [B, S + 1] that B running copies of the environment are in."""
        return np.stack([np.append(self._get(e), 0.0) for e in envs])

    def step(self, states: np.ndarray, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(states [M, S + 1], actions [M, D] or [M]) -> (next states [M, S + 1], rewards [M])."""
        _check_actions(self.action_space, actions)
        env = self.env.unwrapped
        next_states = np.array(states, dtype=np.float64)
        rewards = np.zeros(len(states))
        box = isinstance(self.action_space, BoxSpace)
        for m in np.flatnonzero(next_states[:, -1] == 0.0):
            self._set(self.env, next_states[m, :-1].copy())
            action = actions[m].astype(env.action_space.dtype) if box else int(actions[m])
            _, reward, terminated, _, _ = env.step(action)
            next_states[m, :-1] = self._get(self.env)
            next_states[m, -1] = float(terminated)
            rewards[m] = reward
        return next_states, rewards

    def value(self, states: np.ndarray) -> np.ndarray:
        """The terminal value [M] of states [M, S + 1]: 0 for an ended episode."""
        return np.where(states[:, -1] == 0.0, np.asarray(self._value(states)), 0.0)


def _set_unwrapped_state(env: Any, state: np.ndarray) -> None:
    inner = env.unwrapped
    inner.state = state
    if hasattr(inner, "steps_beyond_terminated"):
        # CartPole pays 0 for a step after its episode ended; a state set anew starts afresh.
        inner.steps_beyond_terminated = None


class LearnedModel:
    """A MuZero network as a planning model over its hidden states, for one-player games.

    step = g (`MuZeroNetwork.dynamics`) and its reward head; value = f's value head;
    `encode(observations)` = h gives the start states. The actions are the network's discrete
    actions. In a two-player game g's reward and f's value belong to the side to move, so their
    sign alternates per ply and one open-loop sequence plays both sides: such a model is refused
    (the tree search in `muzero.search` plans there).
    """

    def __init__(self, network: torch.nn.Module, device: str | torch.device = "cpu") -> None:
        """Plan over `network` (a `muzero.networks.MuZeroNetwork`), put in eval mode on `device`."""
        self.network = network.to(device).eval()
        self.device = torch.device(device)
        self.action_space = DiscreteSpace(int(network.num_actions))

    @classmethod
    def from_checkpoint(
        cls, path: str | Path, averaged: bool = True, device: str = "cpu"
    ) -> LearnedModel:
        """The model of a checkpoint file or run directory (its averaged weights by default)."""
        payload = load_checkpoint(path)
        config = checkpoint_config(payload)
        if not games.spec(config.game.name).single_agent:
            raise PlanningError(
                f"{payload['path']}: a {config.game.name} model plays two sides, whose reward "
                f"and value signs alternate per ply; the planners here serve one-player models "
                f"(plan two-player games with the tree search)"
            )
        network, _ = build_network(config)
        try:
            network.load_state_dict(evaluation_state(payload, averaged))
        except RuntimeError as e:
            raise CheckpointError(
                f"{payload['path']}: its weights do not fit its config ({str(e).splitlines()[0]})"
            ) from None
        return cls(network, device)

    @torch.inference_mode()
    def encode(self, observations: Any) -> torch.Tensor:
        """h: network inputs [B, *observation_shape] -> hidden states [B, *latent_shape]."""
        obs = torch.as_tensor(np.asarray(observations), dtype=torch.float32, device=self.device)
        return self.network.representation(obs)

    @torch.inference_mode()
    def step(self, states: torch.Tensor, actions: np.ndarray) -> tuple[torch.Tensor, np.ndarray]:
        """g: (hidden [M, *latent], actions [M] ints) -> (next hidden [M, *latent], rewards [M])."""
        _check_actions(self.action_space, actions)
        a = torch.as_tensor(np.asarray(actions), dtype=torch.long, device=self.device)
        next_states, reward_logits = self.network.dynamics(states, a)
        rewards = self.network.reward_head.to_scalar(reward_logits)
        return next_states, rewards.double().cpu().numpy()

    @torch.inference_mode()
    def value(self, states: torch.Tensor) -> np.ndarray:
        """f's value [M] of hidden states [M, *latent]."""
        _, value_logits = self.network.prediction(states)
        return self.network.value_head.to_scalar(value_logits).double().cpu().numpy()
