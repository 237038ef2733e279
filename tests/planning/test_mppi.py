import numpy as np
import pytest

from muzero.planning import MPPISettings, PlanningError, plan_mppi
from muzero.planning.mppi import path_integral_weights
from tests.planning.problems import chain_model, line_model


def _samples_and_plan(temperature: float):
    """MPPI's one iteration on the line problem, and the samples it drew (same seed)."""
    settings = MPPISettings(horizon=2, num_samples=32, temperature=temperature, noise_std=0.6)
    plan = plan_mppi(line_model(), np.zeros((1, 1)), settings, np.random.default_rng(3))
    eps = np.random.default_rng(3).standard_normal((1, 32, 2, 1)) * 0.6
    return np.clip(eps, -1, 1), plan


def test_a_vanishing_temperature_picks_the_best_sample():
    samples, plan = _samples_and_plan(1e-9)
    s1 = samples[0, :, 0, 0]
    s2 = s1 + samples[0, :, 1, 0]
    returns = -((s1 - 1) ** 2) - (s2 - 1) ** 2
    np.testing.assert_allclose(plan.actions[0], samples[0, np.argmax(returns)])
    np.testing.assert_allclose(plan.best_return, [returns.max()])


def test_a_large_temperature_averages_every_sample():
    samples, plan = _samples_and_plan(1e9)
    np.testing.assert_allclose(plan.actions[0], samples[0].mean(axis=0), atol=1e-6)


def test_weights_golden():
    w = path_integral_weights(np.array([[0.0, -1.0, -2.0]]), 1.0)
    e = np.exp([0.0, -1.0, -2.0])
    np.testing.assert_allclose(w[0], e / e.sum())


def test_discrete_models_and_bad_settings_are_one_line():
    with pytest.raises(
        PlanningError,
        match="mppi plans over a continuous action box, but this "
        "model has 3 discrete actions: use cem or random_shooting",
    ):
        plan_mppi(chain_model(), np.zeros((1, 1)), MPPISettings(), np.random.default_rng(0))
    with pytest.raises(PlanningError, match="temperature and noise_std must be > 0"):
        MPPISettings(temperature=0.0)
