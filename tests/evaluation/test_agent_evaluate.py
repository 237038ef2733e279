"""The agent API, matches between players, `muzero evaluate`, `muzero play` and the league."""

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from pettingzoo.classic import tictactoe_v3

import games
from muzero import load_agent
from muzero.checkpoint import CheckpointError, save_checkpoint
from muzero.cli import main
from muzero.config import ConfigError, load_config
from muzero.evaluation.league import LeagueSettings, run_league
from muzero.evaluation.matches import (
    OpponentPlayer,
    SearchPlayer,
    evaluate_seats,
    play_games,
)
from muzero.evaluation.play import move_help, play_game
from muzero.networks import MuZeroNetwork

CONFIG = Path(__file__).parents[2] / "configs" / "tictactoe.toml"
TINY = ["network.hidden_size=16", "network.num_layers=1", "search.num_simulations=8"]


def write_checkpoint(directory: Path, step: int, seed: int = 0, extra=()) -> Path:
    config = load_config(CONFIG, [*TINY, *extra])
    torch.manual_seed(seed)
    net = MuZeroNetwork((2, 3, 3), 9, config.network)
    return save_checkpoint(directory, net, None, step, config, (2, 3, 3), 9)


@pytest.fixture
def run_dir(tmp_path) -> Path:
    for i, step in enumerate((100, 200)):
        write_checkpoint(tmp_path / "checkpoints", step, seed=i)
    return tmp_path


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


def test_matches_are_reproducible_and_games_independent():
    a, b = OpponentPlayer("random", "tictactoe"), OpponentPlayer("random", "tictactoe")
    ten = play_games("tictactoe", a, b, 10, seed=3)
    assert np.array_equal(ten, play_games("tictactoe", a, b, 10, seed=3))
    # Game i depends only on the seed and i: the first four of ten are the four-game match.
    assert np.array_equal(ten[:4], play_games("tictactoe", a, b, 4, seed=3))
    assert not np.array_equal(ten, play_games("tictactoe", a, b, 10, seed=4))


def test_perfect_never_loses_and_the_table_counts_both_seats(run_dir):
    agent = load_agent(run_dir / "checkpoints")
    result = evaluate_seats(
        OpponentPlayer("perfect", "tictactoe"),
        OpponentPlayer("random", "tictactoe"),
        "tictactoe",
        30,
        seed=0,
    )
    assert result.first.losses == 0 and result.second.losses == 0
    assert result.first.games == 30 and result.second.games == 30
    assert result.first.wins > 20
    me = SearchPlayer(agent.search, agent.name)
    r = evaluate_seats(me, OpponentPlayer("random", "tictactoe"), "tictactoe", 8, seed=1)
    table = r.table()
    assert "first" in table and "second" in table and "Wilson" in table
    d = r.as_dict()
    assert d["first_wins"] + d["first_draws"] + d["first_losses"] == 8
    lo, hi = d["second_wins_ci95"]
    assert 0 <= lo <= d["second_wins"] / 8 <= hi <= 1


def test_sampled_opening_moves_vary_games_between_deterministic_agents(run_dir):
    agent = load_agent(run_dir / "checkpoints")
    greedy = SearchPlayer(agent.search, "g")
    histories = set()
    board = games.make("tictactoe", 6)
    for player in (greedy, SearchPlayer(agent.search, "s", sample_moves=2)):
        player.reset(6, seed=0)
        actions = player.select(board, np.arange(6))
        histories.add((player.name, len(set(actions.tolist()))))
    assert ("g", 1) in histories
    assert any(name == "s" and n > 1 for name, n in histories)


def test_cli_evaluate_json_and_bad_opponent(run_dir, capsys):
    ckpt = str(run_dir / "checkpoints" / "checkpoint-00000100.pt")
    assert main(["evaluate", ckpt, "--opponent", "random", "--games", "4", "--json"]) == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert out["step"] == 100 and out["first_wins"] + out["first_draws"] + out["first_losses"] == 4
    other = str(run_dir / "checkpoints" / "checkpoint-00000200.pt")
    assert main(["evaluate", ckpt, "--opponent", other, "--games", "2"]) == 0
    assert "checkpoint-00000200.pt" in capsys.readouterr().out
    assert main(["evaluate", ckpt, "--opponent", "alphabeta:3"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("muzero: error: --opponent: unknown opponent 'alphabeta:3' for tictactoe")
    assert len(err.strip().splitlines()) == 1
    assert main(["evaluate", str(run_dir / "nothing.pt")]) == 2
    assert "no such checkpoint" in capsys.readouterr().err


def scripted(lines):
    it = iter(lines)

    def input_fn(prompt):
        try:
            return next(it)
        except StopIteration:
            raise EOFError from None

    return input_fn


def test_play_asks_again_on_bad_input_and_finishes_a_game(run_dir):
    agent = load_agent(run_dir / "checkpoints")
    out: list[str] = []
    # Garbage, an out-of-range move, then every square in turn: taken ones are refused.
    moves = ["hello", "42", *[str(a) for a in range(9)] * 2]
    outcome = play_game(agent, 0, scripted(moves), out.append)
    text = "\n".join(out)
    assert outcome in (1.0, 0.0, -1.0)
    assert "'hello' is not a move number" in text and "42 is not a legal move" in text
    assert "agent plays" in text and "top moves" in text
    assert any(s in text for s in ("you win", "draw", "the agent wins"))


def test_play_quits_on_end_of_input(run_dir):
    agent = load_agent(run_dir / "checkpoints")
    out: list[str] = []
    assert play_game(agent, 1, scripted([]), out.append) is None
    assert out[-1] == "quit"


def test_move_help_draws_tictactoe_squares_in_place():
    legal = np.ones(9, bool)
    legal[4] = False
    text = move_help("tictactoe", legal)
    # Action a is display row a % 3, column a // 3.
    assert text.splitlines()[1:] == ["0 3 6", "1 . 7", "2 5 8"]
    assert move_help("connect_four", np.ones(7, bool)).endswith("0 1 2 3 4 5 6")


def test_league_caches_results_and_plays_only_new_pairs(run_dir):
    settings = LeagueSettings(games=2, num_simulations=4, sample_moves=1, seed=0)
    first = run_league(run_dir, ["random", "perfect"], settings)
    # Players: random, perfect and two checkpoints: 6 pairs, 2 seats, 2 games.
    assert first.played == 6 * 2 * 2
    assert set(first.players) == {
        "random",
        "perfect",
        "checkpoint-00000100.pt",
        "checkpoint-00000200.pt",
    }
    assert first.ratings.elo[first.players.index("random")] == 0.0
    assert first.ratings.elo[first.players.index("perfect")] > 0
    again = run_league(run_dir, ["random", "perfect"], settings)
    assert again.played == 0
    np.testing.assert_allclose(again.ratings.elo, first.ratings.elo)
    write_checkpoint(run_dir / "checkpoints", 300, seed=5)
    third = run_league(run_dir, ["random", "perfect"], settings)
    assert third.played == 4 * 2 * 2  # only the new checkpoint's pairs
    assert "checkpoint-00000300.pt" in third.table()


def test_cli_league_writes_a_plot(run_dir, capsys):
    assert main(["league", str(run_dir), "--games", "2", "--anchors", "random", "--json"]) == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert Path(out["plot"]).stat().st_size > 1000
    assert {p["name"] for p in out["players"]} >= {"random", "checkpoint-00000200.pt"}
    assert main(["league", str(run_dir / "missing")]) == 2
    assert "no checkpoints/ folder" in capsys.readouterr().err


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
