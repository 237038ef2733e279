"""Small closed-form planning problems the planner tests share."""

import numpy as np

from muzero.planning import BoxSpace, DiscreteSpace, SimulatorModel


def line_model() -> SimulatorModel:
    """s' = s + a, a in [-1, 1], reward -(s' - 1)^2: from s = 0 the best action is a* = 1."""

    def step(states, actions):
        nxt = states + actions
        return nxt, -((nxt[:, 0] - 1.0) ** 2)

    return SimulatorModel(step, BoxSpace(np.array([-1.0]), np.array([1.0])))


def target_model() -> SimulatorModel:
    """The state is a target c [D]; reward -|a - c|^2 per step, the state unchanged."""

    def step(states, actions):
        return states, -((actions - states) ** 2).sum(axis=1)

    return SimulatorModel(step, BoxSpace(-np.ones(2), np.ones(2)))


def chain_model(num_actions: int = 3) -> SimulatorModel:
    """Discrete: the state counts steps; action a pays a at step 0 and -a at later steps."""

    def step(states, actions):
        first = states[:, 0] == 0
        reward = np.where(first, actions, -actions).astype(np.float64)
        return states + 1, reward

    return SimulatorModel(step, DiscreteSpace(num_actions))
