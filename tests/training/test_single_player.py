"""Single-agent training: discounted n-step targets, truncation, evaluation and a CartPole run."""

import json
from pathlib import Path

import numpy as np
import pytest

from muzero.config import load_config
from muzero.environment import build_network, make_game
from muzero.evaluation.matches import evaluate_episodes
from muzero.networks.inference import NetworkSearch
from muzero.replay.targets import n_step_values, ply_discount
from muzero.training.run import config_warnings, run_training
from muzero.training.trainer import evaluation_game_config

CARTPOLE = Path(__file__).parents[2] / "configs" / "cartpole.toml"


def test_n_step_targets_paper_discount():
    """z_t = sum_{i<n} g^i u_{t+1+i} + g^n nu_{t+n} with n = 2, g = 0.997 (FIDELITY 4.2)."""
    rewards = np.array([1, 1, 1, 1], np.float32)
    values = np.array([10, 20, 30, 40], np.float32)
    g = ply_discount(0.997, two_player=False)
    z = n_step_values(rewards, values, td_steps=2, discount=g, terminated=True)
    np.testing.assert_allclose(z, [1 + g + g * g * 30, 1 + g + g * g * 40, 1 + g, 1], rtol=1e-6)
    # Truncated (CartPole's 500-step cap): bootstrap from the last search value instead of 0.
    z = n_step_values(rewards, values, td_steps=2, discount=g, terminated=False)
    np.testing.assert_allclose(z[2:], [1 + g * 40, 40], rtol=1e-6)


def test_evaluate_episodes_returns_one_value_per_episode():
    config = load_config(CARTPOLE, ["search.num_simulations=2"])
    network, _ = build_network(config)
    search = NetworkSearch(network, config.search, config.game.discount, two_player=False)
    game = make_game(config, 3, seed=0, evaluation=True)
    returns = evaluate_episodes(search, game, 5, np.random.default_rng(0))
    assert returns.shape == (5,) and (returns >= 1).all() and (returns <= 500).all()


@pytest.mark.parametrize(
    ("game_cap", "eval_cap", "want"), [(0, 0, 0), (0, 20, 20), (500, 20, 20), (10, 20, 10)]
)
def test_evaluation_max_moves_lowers_the_game_cap_only(game_cap, eval_cap, want):
    """evaluation.max_moves cuts in-training episodes; it never lengthens the game's own cap."""
    config = load_config(
        CARTPOLE, [f"game.max_moves={game_cap}", f"evaluation.max_moves={eval_cap}"]
    )
    assert evaluation_game_config(config).game.max_moves == want
    assert config.game.max_moves == game_cap  # the training game keeps its cap


def test_evaluation_max_moves_truncates_episodes():
    """Capped at 7 moves, no CartPole episode returns more than 7 (uncapped, these untrained
    episodes return 9-10); the warning names the key when the game is played against an
    opponent instead."""
    config = load_config(CARTPOLE, ["search.num_simulations=2", "evaluation.max_moves=7"])
    network, _ = build_network(config)
    search = NetworkSearch(network, config.search, config.game.discount, two_player=False)
    game = make_game(evaluation_game_config(config), 3, seed=0, evaluation=True)
    returns = evaluate_episodes(search, game, 4, np.random.default_rng(0))
    assert returns.shape == (4,) and (returns <= 7).all() and (returns >= 1).all()
    board = load_config(Path(CARTPOLE).parent / "tictactoe.toml", ["evaluation.max_moves=3"])
    assert any("evaluation.max_moves" in w for w in config_warnings(board))
    assert not any("evaluation.max_moves" in w for w in config_warnings(config))


@pytest.mark.parametrize("bootstrap", ["search", "target"])
def test_cartpole_sync_run_lowers_the_loss_and_evaluates(tmp_path, bootstrap):
    config = load_config(
        CARTPOLE,
        [
            f"replay.value_bootstrap={bootstrap}",
            "training.target_update_interval=50",
            "training.training_steps=120",
            "training.min_replay_positions=200",
            "training.log_interval_seconds=0",
            "training.checkpoint_interval=60",
            "search.num_simulations=4",
            "selfplay.games_per_actor=8",
            "training.batch_size=32",
            "evaluation.games=2",
            "evaluation.interval_steps=120",
            "evaluation.num_simulations=2",
            "evaluation.max_moves=6",  # CartPole lasts 8-10 moves untrained: the cap must bind
        ],
    )
    run_dir = tmp_path / "run"
    trainer = run_training(config, run_dir, sync=True)
    assert trainer.learner.step == 120
    metrics = [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines()]
    losses = [m["loss"] for m in metrics if "loss" in m]
    assert np.mean(losses[-10:]) < 0.9 * np.mean(losses[:10])
    evaluations = [m for m in metrics if "eval_mean_return" in m]
    assert evaluations and all(m["eval_max_return"] <= 6 for m in evaluations)
    if bootstrap == "target":  # theta^- was made at the first step and refreshed at 50 and 100
        assert trainer.learner._target_step == 100
    else:
        assert trainer.learner.target_network is None
