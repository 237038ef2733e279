import numpy as np
import pytest

from muzero.planning import (
    BoxSpace,
    CEMSettings,
    Plan,
    PlanningError,
    ShootingSettings,
    SimulatorModel,
    get_planner,
    plan_cem,
    plan_random_shooting,
    sequence_returns,
)
from tests.planning.problems import line_model


def walk_model(with_value: bool) -> SimulatorModel:
    """s' = s + a; going left pays 0.1 per unit now, the value V(s) = s pays for going right."""

    def step(states, actions):
        return states + actions, -0.1 * actions[:, 0]

    value = (lambda states: states[:, 0]) if with_value else None
    return SimulatorModel(step, BoxSpace(np.array([-1.0]), np.array([1.0])), value)


def test_the_objective_discounts_rewards_and_adds_the_terminal_value():
    actions = np.array([0.5, -1.0, 1.0]).reshape(1, 1, 3, 1)
    returns, evaluations = sequence_returns(walk_model(True), np.zeros((1, 1)), actions, 0.9)
    # Rewards -0.05, 0.1, -0.1; s_3 = 0.5.
    assert returns[0, 0] == pytest.approx(-0.05 + 0.9 * 0.1 - 0.81 * 0.1 + 0.729 * 0.5)
    assert evaluations == 3
    returns, _ = sequence_returns(walk_model(True), np.zeros((1, 1)), actions, 0.9, False)
    assert returns[0, 0] == pytest.approx(-0.05 + 0.9 * 0.1 - 0.81 * 0.1)


@pytest.mark.parametrize(
    "planner, settings",
    [
        ("random_shooting", ShootingSettings(horizon=2, num_samples=64)),
        ("cem", CEMSettings(horizon=2, num_samples=64, num_elites=8, iterations=3)),
    ],
)
def test_the_terminal_value_turns_the_plan_towards_the_reward_beyond_the_horizon(planner, settings):
    entry = get_planner(planner)
    first = []
    for with_value in (False, True):
        plan = entry.plan(
            walk_model(with_value), np.zeros((1, 1)), settings, np.random.default_rng(0)
        )
        first.append(plan.first_action()[0, 0])
    assert first[0] < -0.5 and first[1] > 0.5


def test_repeated_states_line_up_with_their_sequences():
    # Two start states, each scored with the same sequences: J differs by the state alone.
    actions = np.broadcast_to(np.array([0.2, 0.7]).reshape(1, 2, 1, 1), (2, 2, 1, 1))
    returns, _ = sequence_returns(line_model(), np.array([[0.0], [1.0]]), actions, 1.0)
    np.testing.assert_allclose(returns, [[-0.64, -0.09], [-0.04, -0.49]])


def test_a_plan_shifted_for_the_next_decision_repeats_its_last_step():
    plan = Plan(np.array([[[1.0], [2.0], [3.0]]]), np.zeros(1), 9, spread=np.ones((1, 3, 1)))
    shifted = plan.shifted()
    assert shifted.actions.ravel().tolist() == [2.0, 3.0, 3.0]
    assert shifted.spread is None and shifted.evaluations == 0
    assert plan.first_action().tolist() == [[1.0]]


def test_bad_input_is_one_clear_line():
    with pytest.raises(PlanningError, match="random_shooting: the horizon must be at least 1"):
        ShootingSettings(horizon=0)
    with pytest.raises(
        PlanningError, match=r"action 1.5 outside the box \[-1, 1\] \(dimension 0\)"
    ):
        line_model().step(np.zeros((2, 1)), np.array([[0.0], [1.5]]))
    warm = Plan(np.full((1, 1, 1), -3.0), np.zeros(1), 0)
    with pytest.raises(PlanningError, match=r"warm-start action -3 outside the box \[-1, 1\]"):
        plan_cem(
            line_model(),
            np.zeros((1, 1)),
            CEMSettings(horizon=1),
            np.random.default_rng(0),
            warm_start=warm,
        )
    with pytest.raises(PlanningError, match="unknown planner 'ilqr'; known: random_shooting, cem"):
        get_planner("ilqr")
    with pytest.raises(PlanningError, match=r"a legal mask must be \[B, A\] = \[1, 3\]"):
        from tests.planning.problems import chain_model

        plan_random_shooting(
            chain_model(),
            np.zeros((1, 1)),
            ShootingSettings(),
            np.random.default_rng(0),
            legal_mask=np.ones((1, 2), bool),
        )
    with pytest.raises(PlanningError, match="a box needs finite low < high"):
        BoxSpace(np.array([1.0]), np.array([1.0]))
