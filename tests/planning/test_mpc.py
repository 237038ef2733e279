import gymnasium
import numpy as np
import pytest

from muzero.planning import MPC, CEMSettings, PlanningError, ShootingSettings, run_episodes
from muzero.planning.pendulum import angle_normalize, pendulum_model, pendulum_states
from tests.planning.problems import chain_model, line_model


def test_mpc_with_cem_on_the_closed_form_model_swings_the_pendulum_up():
    env = gymnasium.make("Pendulum-v1")
    env.reset(seed=0)
    env.unwrapped.state = np.array([np.pi, 0.0])  # hanging down, at rest
    settings = CEMSettings(horizon=20, num_samples=64, num_elites=8, iterations=3)
    controller = MPC(pendulum_model(), "cem", settings, np.random.default_rng(0))
    angles = []
    for _ in range(100):
        action = controller.act(pendulum_states([env]))
        env.step(action[0].astype(np.float32))
        angles.append(abs(angle_normalize(env.unwrapped.state[0])))
    assert max(angles[:20]) > 2.0  # it has to swing: torque 2 cannot lift it straight up
    assert max(angles[-20:]) < 0.1  # and then it stays upright
    assert controller.evaluations == 100 * 3 * 64 * 20


def test_each_decision_starts_from_the_last_plan_shifted():
    calls = []

    def planner(model, states, settings, rng, warm_start=None, legal_mask=None):
        from muzero.planning import Plan

        calls.append(None if warm_start is None else warm_start.actions.ravel().tolist())
        step = len(calls)
        return Plan(np.array([[[0.1 * step], [0.2 * step]]]), np.zeros(1), 2)

    controller = MPC(line_model(), planner, ShootingSettings(horizon=2), np.random.default_rng(0))
    controller.act(np.zeros((1, 1)))
    controller.act(np.zeros((1, 1)))
    controller.reset()
    controller.act(np.zeros((1, 1)))
    assert calls == [None, [0.2, 0.2], None]
    assert controller.evaluations == 6


def test_episodes_run_in_lockstep_until_each_ends():
    envs = [gymnasium.make("Pendulum-v1", max_episode_steps=m) for m in (3, 5)]
    settings = ShootingSettings(horizon=2, num_samples=8)
    controller = MPC(pendulum_model(), "random_shooting", settings, np.random.default_rng(0))
    episodes = run_episodes(controller, envs, pendulum_states, seeds=[0, 1])
    assert episodes.lengths.tolist() == [3, 5]
    assert episodes.evaluations == 5 * 2 * 8 * 2  # five decisions over both environments
    assert (episodes.returns < 0).all()


def test_a_continuous_planner_for_a_discrete_model_is_one_line():
    with pytest.raises(
        PlanningError,
        match="cmaes plans over a continuous action box, but this "
        "model has 3 discrete actions: use cem or random_shooting",
    ):
        MPC(chain_model(), "cmaes", None, np.random.default_rng(0))
