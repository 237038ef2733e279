import numpy as np

from muzero.planning import Plan, ShootingSettings, plan_random_shooting
from muzero.planning.shooting import uniform_legal_actions
from tests.planning.problems import chain_model, line_model


def test_the_best_score_improves_with_the_number_of_samples_on_a_fixed_seed():
    best = []
    for n in (1, 10, 100, 1000):
        settings = ShootingSettings(horizon=2, num_samples=n)
        plan = plan_random_shooting(
            line_model(), np.zeros((1, 1)), settings, np.random.default_rng(0)
        )
        assert plan.evaluations == n * 2
        best.append(plan.best_return[0])
    assert all(a < b for a, b in zip(best, best[1:], strict=False))
    assert best[-1] > -0.01  # a* = (1, 0): J = 0


def test_the_plan_is_the_best_sequence_and_its_return_is_that_sequences():
    settings = ShootingSettings(horizon=3, num_samples=50)
    plan = plan_random_shooting(line_model(), np.zeros((3, 1)), settings, np.random.default_rng(2))
    assert plan.actions.shape == (3, 3, 1)
    s, total = np.zeros(3), np.zeros(3)
    for t in range(3):
        s = s + plan.actions[:, t, 0]
        total += -((s - 1) ** 2)
    np.testing.assert_allclose(plan.best_return, total)


def test_a_warm_start_is_one_of_the_candidates():
    warm = Plan(np.array([[[1.0], [0.0]]]), np.zeros(1), 0)
    settings = ShootingSettings(horizon=2, num_samples=3)
    plan = plan_random_shooting(
        line_model(), np.zeros((1, 1)), settings, np.random.default_rng(0), warm_start=warm
    )
    np.testing.assert_array_equal(plan.actions, warm.actions)
    assert plan.best_return[0] == 0.0


def test_discrete_first_actions_are_uniform_over_the_legal_ones():
    mask = np.array([[False, True, False, True], [True, False, False, False]])
    draws = uniform_legal_actions(mask, 2000, np.random.default_rng(0))
    assert set(np.unique(draws[0])) == {1, 3} and abs((draws[0] == 1).mean() - 0.5) < 0.04
    assert (draws[1] == 0).all()
    settings = ShootingSettings(horizon=2, num_samples=200)
    legal = np.array([[True, True, False]])
    plan = plan_random_shooting(
        chain_model(), np.zeros((1, 1)), settings, np.random.default_rng(0), legal_mask=legal
    )
    assert plan.actions.tolist() == [[1, 0]]
