from pathlib import Path

import gymnasium
import numpy as np
import pytest
import torch

from muzero.checkpoint import save_checkpoint
from muzero.config import NetworkConfig, load_config
from muzero.environment import build_network
from muzero.networks import MuZeroNetwork
from muzero.planning import (
    DiscreteSpace,
    GymnasiumModel,
    LearnedModel,
    PlanningError,
    ShootingSettings,
    plan_random_shooting,
    sequence_returns,
)
from muzero.planning.pendulum import pendulum_model, pendulum_states

CONFIGS = Path(__file__).parents[2] / "configs"


def test_the_closed_form_pendulum_steps_as_gymnasium_does():
    env = gymnasium.make("Pendulum-v1")
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    states = np.column_stack([rng.uniform(-4, 4, 20), rng.uniform(-8, 8, 20)])
    actions = rng.uniform(-2, 2, (20, 1))
    nxt, rewards = pendulum_model().step(states, actions)
    for m in range(20):
        env.unwrapped.state = states[m].copy()
        _, reward, *_ = env.unwrapped.step(actions[m].astype(np.float32))
        np.testing.assert_allclose(env.unwrapped.state, nxt[m], rtol=1e-6, atol=1e-6)
        assert reward == pytest.approx(rewards[m], abs=1e-5)
    np.testing.assert_array_equal(pendulum_states([env]), [env.unwrapped.state])


def test_a_gymnasium_model_sets_the_state_and_steps_it():
    env = gymnasium.make("Pendulum-v1")
    env.reset(seed=1)
    model = GymnasiumModel(env)
    states = model.states_of([env, env])
    assert states.shape == (2, 3) and (states[:, -1] == 0).all()
    nxt, rewards = model.step(states, np.array([[2.0], [-2.0]]))
    want, want_rewards = pendulum_model().step(states[:, :2], np.array([[2.0], [-2.0]]))
    np.testing.assert_allclose(nxt[:, :2], want, atol=1e-6)
    np.testing.assert_allclose(rewards, want_rewards, atol=1e-5)


def test_an_ended_episode_is_absorbing_in_a_gymnasium_model():
    env = gymnasium.make("CartPole-v1")
    env.reset(seed=0)
    model = GymnasiumModel(env, value_fn=lambda s: np.full(len(s), 5.0))
    assert model.action_space == DiscreteSpace(2)
    # One step from a pole nearly fallen ends the episode; the next steps pay nothing.
    start = np.array([[0.0, 0.0, 0.2, 2.0, 0.0], [0.0, 0.0, 0.2, 2.0, 0.0]])
    actions = np.zeros((2, 1, 3), dtype=np.int64)
    returns, _ = sequence_returns(model, start, actions, 1.0)
    # CartPole's reward of the ending step, then 0, and V = 0; the second start ends afresh.
    assert returns.tolist() == [[1.0], [1.0]]


def tiny_network(seed: int = 0) -> MuZeroNetwork:
    torch.manual_seed(seed)
    config = NetworkConfig(backbone="mlp", hidden_size=8, num_layers=1)
    return MuZeroNetwork((4,), 3, config)


def test_a_learned_model_rolls_g_and_adds_f_value_as_documented():
    network = tiny_network()
    model = LearnedModel(network)
    obs = torch.randn(2, 4)
    hidden = model.encode(obs.numpy())
    assert hidden.shape == (2, 8)
    actions = np.array([[[0, 2], [1, 1]], [[2, 0], [0, 0]]])  # [B=2, N=2, H=2]
    returns, evaluations = sequence_returns(model, hidden, actions, 0.9)
    assert returns.shape == (2, 2) and evaluations == 8
    with torch.no_grad():
        for b in range(2):
            for n in range(2):
                s = network.representation(obs[b : b + 1])
                total = 0.0
                for t in range(2):
                    s, logits = network.dynamics(s, torch.tensor([actions[b, n, t]]))
                    total += 0.9**t * network.reward_head.to_scalar(logits).item()
                total += 0.81 * network.value_head.to_scalar(network.prediction(s)[1]).item()
                assert returns[b, n] == pytest.approx(total, abs=1e-6)
    plan = plan_random_shooting(
        model,
        hidden,
        ShootingSettings(horizon=3, num_samples=5),
        np.random.default_rng(0),
        legal_mask=np.array([[1, 0, 1]] * 2),
    )
    assert plan.actions.shape == (2, 3) and set(plan.actions[:, 0]) <= {0, 2}


def test_a_learned_model_loads_a_one_player_checkpoint_and_refuses_a_two_player_one(tmp_path):
    config = load_config(CONFIGS / "cartpole.toml", ["network.hidden_size=8"])
    torch.manual_seed(0)
    network, probe = build_network(config)
    save_checkpoint(
        tmp_path / "cp", network, None, 3, config, probe.observation_shape, probe.num_actions
    )
    model = LearnedModel.from_checkpoint(tmp_path / "cp")
    assert model.action_space == DiscreteSpace(2)
    hidden = model.encode(np.zeros((1, *probe.observation_shape)))
    torch.testing.assert_close(hidden, network.representation(torch.zeros(1, 4)))
    board = load_config(CONFIGS / "tictactoe.toml", ["network.hidden_size=8"])
    save_checkpoint(
        tmp_path / "ttt", MuZeroNetwork((2, 3, 3), 9, board.network), None, 1, board, (2, 3, 3), 9
    )
    with pytest.raises(
        PlanningError,
        match="a tictactoe model plays two sides, whose reward and value signs alternate per ply",
    ):
        LearnedModel.from_checkpoint(tmp_path / "ttt")


def test_actions_outside_the_action_space_are_one_line():
    model = LearnedModel(tiny_network())
    with pytest.raises(
        PlanningError,
        match="discrete actions must be ints .M. in 0..2, got shape "
        r"\[2\] and action 3",
    ):
        model.step(torch.zeros(2, 8), np.array([0, 3]))
