"""Matches between players, both-seat results and `muzero evaluate`."""

import json

import numpy as np

import games
from muzero import load_agent
from muzero.cli import main
from muzero.evaluation.matches import (
    OpponentPlayer,
    SearchPlayer,
    evaluate_seats,
    play_games,
)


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
