import cma
import numpy as np

from muzero.planning import BoxSpace, CMAESSettings, SimulatorModel, plan_cmaes
from muzero.planning.cmaes import library_options
from tests.planning.problems import target_model


def rosenbrock_model() -> SimulatorModel:
    """Actions x_0..x_{H-1} in [-2, 2]; the state carries x_{t-1}; the rewards sum to minus the
    Rosenbrock function sum_t 100 (x_t - x_{t-1}^2)^2 + (1 - x_{t-1})^2 of the whole sequence."""

    def step(states, actions):
        previous, started = states[:, 0], states[:, 1] > 0
        x = actions[:, 0]
        cost = 100 * (x - previous**2) ** 2 + (1 - previous) ** 2
        return np.stack([x, np.ones_like(x)], axis=1), np.where(started, -cost, 0.0)

    return SimulatorModel(step, BoxSpace(np.array([-2.0]), np.array([2.0])))


def library_run(f, dim: int, sigma: float, settings: CMAESSettings, seed: int) -> np.ndarray:
    """The library's own ask-tell loop on f with the planner's options: its final mean."""
    es = cma.CMAEvolutionStrategy(
        np.zeros(dim), sigma, library_options(settings.num_samples, np.random.default_rng(seed))
    )
    for _ in range(settings.iterations):
        if es.stop():
            break
        x = es.ask()
        es.tell(x, [f(xi) for xi in x])
    return es.mean


def test_the_planner_is_the_library_on_the_sphere():
    settings = CMAESSettings(horizon=3, num_samples=8, iterations=100, init_sigma=0.3)
    state = np.array([[0.3, -0.2]])  # the sphere's center, inside the box [-1, 1]^2
    plan = plan_cmaes(target_model(), state, settings, np.random.default_rng(5))
    center = np.tile(state[0], 3)
    reference = library_run(
        lambda x: cma.ff.sphere(np.clip(x, -1, 1) - center), 6, 0.3, settings, 5
    )
    np.testing.assert_allclose(plan.actions.reshape(-1), reference, rtol=0, atol=1e-12)
    np.testing.assert_allclose(plan.actions[0], np.tile(state, (3, 1)), atol=1e-3)
    assert plan.evaluations == 100 * 8 * 3


def test_the_planner_is_the_library_on_rosenbrock():
    settings = CMAESSettings(horizon=4, num_samples=12, iterations=150, init_sigma=0.25)
    plan = plan_cmaes(rosenbrock_model(), np.zeros((1, 2)), settings, np.random.default_rng(0))
    reference = library_run(lambda x: cma.ff.rosen(2 * np.clip(x, -1, 1)), 4, 0.25, settings, 0)
    np.testing.assert_allclose(plan.actions.reshape(-1), 2 * reference, rtol=0, atol=1e-12)
    np.testing.assert_allclose(plan.actions.reshape(-1), np.ones(4), atol=1e-3)  # the minimum


def test_every_start_state_gets_its_own_strategy():
    settings = CMAESSettings(horizon=2, num_samples=8, iterations=100, init_sigma=0.3)
    states = np.array([[0.5, 0.5], [-0.6, 0.1]])
    plan = plan_cmaes(target_model(), states, settings, np.random.default_rng(1))
    np.testing.assert_allclose(plan.actions, np.repeat(states[:, None], 2, axis=1), atol=1e-3)
    assert plan.spread.shape == (2, 2, 2)
