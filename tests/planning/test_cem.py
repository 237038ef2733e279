import numpy as np
import pytest

from muzero.planning import CEMSettings, PlanningError, plan_cem
from muzero.planning.cem import cem_iteration, sample_categorical
from tests.planning.problems import chain_model, line_model

START = np.zeros((1, 1))


def test_first_iteration_keeps_the_two_best_samples_and_refits_to_them():
    # Mean 0 and standard deviation 1, so the noise is the samples themselves.
    noise = np.array([-0.5, 0.0, 0.5, 0.8]).reshape(1, 4, 1, 1)
    settings = CEMSettings(horizon=1, num_samples=4, num_elites=2, init_std=1.0, min_std=0.0)
    step = cem_iteration(
        line_model(), START, np.zeros((1, 1, 1)), np.ones((1, 1, 1)), noise, settings
    )
    np.testing.assert_allclose(step.returns[0], [-2.25, -1.0, -0.25, -0.04])
    assert step.elites.tolist() == [[3, 2]]  # 0.8, then 0.5
    np.testing.assert_allclose(step.mean.ravel(), [0.65])
    np.testing.assert_allclose(step.std.ravel(), [0.15])
    assert step.evaluations == 4


def test_five_iterations_reach_the_best_action_at_the_edge_of_the_box():
    settings = CEMSettings(horizon=1, num_samples=20, num_elites=5, iterations=5, init_std=1.0)
    plan = plan_cem(line_model(), START, settings, np.random.default_rng(0))
    assert abs(plan.actions[0, 0, 0] - 1.0) < 0.01
    assert plan.evaluations == 5 * 20
    assert plan.spread.shape == (1, 1, 1)


def test_one_iteration_with_every_sample_elite_moves_the_mean_to_the_samples_mean():
    rng = np.random.default_rng(1)
    noise = rng.standard_normal((2, 16, 3, 1))
    settings = CEMSettings(horizon=3, num_samples=16, num_elites=16, init_std=0.3)
    mean = np.full((2, 3, 1), 0.2)
    step = cem_iteration(
        line_model(), np.zeros((2, 1)), mean, np.full((2, 3, 1), 0.3), noise, settings
    )
    np.testing.assert_allclose(step.mean, step.samples.mean(axis=1))


def test_smoothing_keeps_a_share_of_the_old_mean_and_the_floor_holds_the_std():
    noise = np.array([0.9, 1.0]).reshape(1, 2, 1, 1)
    settings = CEMSettings(horizon=1, num_samples=2, num_elites=1, smoothing=0.25, min_std=0.1)
    step = cem_iteration(
        line_model(), START, np.zeros((1, 1, 1)), np.ones((1, 1, 1)), noise, settings
    )
    # The elite is a = 1.0: mean 0.25 * 0 + 0.75 * 1.0; std max(0.25 * 1 + 0.75 * 0, 0.1).
    np.testing.assert_allclose([step.mean.item(), step.std.item()], [0.75, 0.25])


def test_discrete_cem_finds_the_best_sequence_and_respects_the_legal_mask():
    # Best: the largest first action, then action 0 at every later step.
    settings = CEMSettings(horizon=3, num_samples=64, num_elites=8, iterations=4)
    states = np.zeros((2, 1))
    mask = np.array([[True, True, True], [True, True, False]])
    plan = plan_cem(chain_model(), states, settings, np.random.default_rng(0), legal_mask=mask)
    assert plan.actions.tolist() == [[2, 0, 0], [1, 0, 0]]
    assert plan.probs.shape == (2, 3, 3) and plan.probs[1, 0, 2] == 0.0
    np.testing.assert_allclose(plan.best_return, [2.0, 1.0])


def test_categorical_draws_follow_their_probabilities():
    probs = np.array([[[0.0, 1.0, 0.0], [0.5, 0.0, 0.5]]])
    draws = sample_categorical(probs, 4000, np.random.default_rng(0))
    assert (draws[0, :, 0] == 1).all()
    assert set(np.unique(draws[0, :, 1])) == {0, 2}
    assert abs((draws[0, :, 1] == 0).mean() - 0.5) < 0.03


def test_bad_settings_are_one_line():
    with pytest.raises(PlanningError, match="cem: the horizon must be at least 1 step, got 0"):
        CEMSettings(horizon=0)
    with pytest.raises(PlanningError, match="elites must lie in 1..num_samples = 10, got 20"):
        CEMSettings(num_samples=10, num_elites=20)
