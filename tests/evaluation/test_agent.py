"""The agent API: checkpoints acting on what an environment hands out, and their errors."""

from pathlib import Path

import numpy as np
import pytest
import torch
from pettingzoo.classic import tictactoe_v3

import games
from muzero import load_agent
from muzero.checkpoint import CheckpointError, save_checkpoint
from muzero.config import ConfigError, load_config
from tests.evaluation.checkpoints import write_checkpoint


def test_agent_plays_pettingzoo_observations_and_matches_our_game(run_dir):
    agent = load_agent(run_dir / "checkpoints", num_simulations=16)
    assert (
        agent.step == 200
        and agent.game == "tictactoe"
        and agent.search.config.num_simulations == 16
    )
    env = tictactoe_v3.env()
    env.reset(seed=0)
    ours = games.make("tictactoe", 1)
    for _agent_name in env.agent_iter():
        obs, _, term, trunc, _ = env.last()
        if term or trunc:
            env.step(None)
            continue
        action = agent.act(obs["observation"], obs["action_mask"])
        assert obs["action_mask"][action] == 1
        # The same position through our own adapter gives the same search and move.
        same = agent.analyse_batch(ours.observation(), ours.legal_mask())[0]
        assert same.action == action
        env.step(action)
        ours.step(np.array([action]))
    analysis = agent.analyse(np.zeros((3, 3, 2), np.int8))
    assert analysis.visit_counts.sum() == 16
    assert analysis.prior.sum() == pytest.approx(1.0, abs=1e-5)
    assert analysis.policy.sum() == pytest.approx(1.0, abs=1e-5)
    assert len(analysis.top_moves(3)) == 3
    # Only moves the search gave weight to are listed.
    tops = agent.analyse(np.ones((3, 3, 2), np.int8) * 0, np.eye(9, dtype=bool)[4]).top_moves(3)
    assert tops == [(4, 1.0, tops[0][2])]


def test_agent_rejects_bad_inputs(run_dir):
    agent = load_agent(run_dir / "checkpoints")
    with pytest.raises(ValueError, match="neither the environment's nor the network's"):
        agent.act(np.zeros((4, 4)))
    with pytest.raises(ValueError, match="9 entries"):
        agent.act(np.zeros((3, 3, 2)), np.ones(7))
    with pytest.raises(ConfigError, match="num_simulation"):
        load_agent(run_dir / "checkpoints", num_simulation=3)


def test_checkpoint_errors_say_what_is_wrong(tmp_path):
    path = write_checkpoint(tmp_path, 1)
    with pytest.raises(CheckpointError, match="checkpoint of 'tictactoe', but 'connect_four'"):
        load_agent(path, game="connect_four")
    # Weights of a 16-wide network under a config that says 32.
    payload = torch.load(path, weights_only=True)
    payload["config_toml"] = payload["config_toml"].replace("hidden_size = 16", "hidden_size = 32")
    torch.save(payload, tmp_path / "shape.pt")
    with pytest.raises(CheckpointError, match="do not fit the network.*shape mismatch"):
        load_agent(tmp_path / "shape.pt")
    payload["format_version"] = 99
    torch.save(payload, tmp_path / "newer.pt")
    with pytest.raises(CheckpointError, match="format 99 is newer"):
        load_agent(tmp_path / "newer.pt")
    # The `latest` pointer file loads what it names; a dangling pointer says so.
    write_checkpoint(tmp_path / "run", 5)
    assert load_agent(tmp_path / "run" / "latest").step == 5
    (tmp_path / "run" / "latest").write_text("checkpoint-00000099.pt")
    with pytest.raises(CheckpointError, match="latest: names a checkpoint that is not in"):
        load_agent(tmp_path / "run" / "latest")
    (tmp_path / "bad.pt").write_bytes(b"not a checkpoint at all")
    with pytest.raises(CheckpointError, match="bad.pt: not a readable checkpoint"):
        load_agent(tmp_path / "bad.pt")


CONFIGS = Path(__file__).parents[2] / "configs"


def gym_checkpoint(tmp_path: Path, config_name: str, extra=()) -> Path:
    from muzero.environment import build_network

    config = load_config(CONFIGS / config_name, ["search.num_simulations=4", *extra])
    network, probe = build_network(config)
    return save_checkpoint(
        tmp_path, network, None, 7, config, probe.observation_shape, probe.num_actions
    )


def test_agent_acts_on_raw_gymnasium_observations(tmp_path):
    import gymnasium

    agent = load_agent(gym_checkpoint(tmp_path, "cartpole.toml"))
    env = gymnasium.make("CartPole-v1")
    obs, _ = env.reset(seed=0)
    for _ in range(5):
        obs, *_ = env.step(agent.act(obs))
    assert not agent.two_player
    returns = evaluate_agent_episodes_for_test(agent)
    assert returns.shape == (3,) and (returns >= 1).all()


def evaluate_agent_episodes_for_test(agent):
    from muzero.evaluation.matches import evaluate_agent_episodes

    searched = evaluate_agent_episodes(agent, 3, seed=0)
    raw = evaluate_agent_episodes(agent, 3, seed=0, raw_policy=True)
    assert raw.shape == searched.shape
    return searched


def test_agent_history_matches_the_training_frame_stack(tmp_path):
    from minatar.gym import register_envs  # noqa: F401  (the adapter registers on use)

    from muzero.environment import make_game

    path = gym_checkpoint(tmp_path, "minatar_breakout.toml", ["game.stack_frames=3"])
    agent = load_agent(path)
    game = make_game(agent.config, 1, seed=5)  # FrameStack over the MinAtar adapter
    assert agent.observation_shape == game.observation_shape == (4 * 3 + 3, 10, 10)
    rng = np.random.default_rng(0)
    for step in range(6):
        raw = np.moveaxis(game.frame()[0], 0, -1)  # as MinAtar's gymnasium env hands it out
        mine = agent.encoder.encode(raw)
        np.testing.assert_array_equal(mine, game.observation()[0], err_msg=f"step {step}")
        action = int(rng.integers(game.num_actions))
        agent.encoder.record_action(action)
        game.step(np.array([action]))
    agent.reset()
    first = agent.encoder.encode(np.moveaxis(game.frame()[0], 0, -1))
    assert first[: 4 * 2].sum() == 0 and first[-3:].sum() == 0, "a new episode has no history"


@pytest.mark.parametrize("stack", [1, 4])
def test_agent_transposes_seaquest_frames_whose_shape_is_the_networks(tmp_path, stack):
    """MinAtar Seaquest's raw frames are [10, 10, 10] H, W, C, the network's input C, H, W: the
    agent must still encode them, not take them for encoded ones."""
    import gymnasium
    import minatar.gym

    minatar.gym.register_envs()
    agent = load_agent(
        gym_checkpoint(tmp_path, "minatar_seaquest.toml", [f"game.stack_frames={stack}"])
    )
    env = gymnasium.make("MinAtar/Seaquest-v0")
    raw, _ = env.reset(seed=0)
    raw, *_ = env.step(4)  # down: the sub leaves the surface, so the frame is not symmetric
    frame = np.moveaxis(np.asarray(raw), -1, 0)
    assert not np.array_equal(frame, np.asarray(raw))
    encoded = agent.encoder.encode(raw)
    newest = encoded[10 * (stack - 1) : 10 * stack]  # stacks hold the oldest frame first
    assert np.array_equal(newest, frame)
    if stack == 1:  # the search sees the frame the game adapter gives self-play
        legal = np.ones((1, agent.num_actions), bool)
        searched = agent.analyse(raw)
        assert np.allclose(searched.prior, agent.analyse_batch(frame[None], legal)[0].prior)
