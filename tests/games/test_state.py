"""Batched positions of the board kernels: get_state / set_state round-trip, positions rebuilt
from observations, and a clear error from games that have no rules model."""

from __future__ import annotations

import numpy as np
import pytest

import games
from games.base import GameDefaults, NoRulesModel

BOARD_GAMES = ["tictactoe", "connect_four"]


def played(name: str, num_envs: int, plies: int, seed: int) -> games.VectorGame:
    """`num_envs` games after `plies` random legal moves; finished games restart after 5 plies."""
    rng = np.random.default_rng(seed)
    game = games.make(name, num_envs)
    for ply in range(plies):
        legal = game.legal_mask()
        game.step(np.where(legal, rng.random(legal.shape), -1.0).argmax(1))
        if ply % 5 == 4:
            game.reset(game.is_over())
    return game


def same_games(a: games.VectorGame, b: games.VectorGame) -> None:
    assert np.array_equal(a.observation(), b.observation())
    assert np.array_equal(a.legal_mask(), b.legal_mask())
    assert np.array_equal(a.to_play(), b.to_play())
    assert np.array_equal(a.is_over(), b.is_over())
    assert np.array_equal(a.winner(), b.winner())


def test_state_shapes_golden() -> None:
    """Tic-tac-toe: 10 cells (9 and the sentinel), 4 scalars, 9 history slots; connect four: 43,
    4, 42 and the 7 column heights."""
    assert games.make("tictactoe", 3).get_state().shape == (3, 23)
    assert games.make("connect_four", 2).get_state().shape == (2, 96)
    assert games.make("connect_four", 2).get_state().dtype == np.int16


@pytest.mark.parametrize("name", BOARD_GAMES)
def test_get_set_state_round_trips_and_plays_on_identically(name: str) -> None:
    original = played(name, 64, 13, seed=0)
    state = original.get_state()
    copy = games.make(name, 64)
    copy.set_state(state)
    assert np.array_equal(copy.get_state(), state)
    same_games(copy, original)
    assert [copy.history(b) for b in range(64)] == [original.history(b) for b in range(64)]
    rng = np.random.default_rng(1)
    for _ in range(6):
        legal = original.legal_mask()
        actions = np.where(legal, rng.random(legal.shape), -1.0).argmax(1)
        assert all(
            np.array_equal(x, y)
            for x, y in zip(original.step(actions), copy.step(actions), strict=True)
        )
        same_games(copy, original)
    # The copy is its own: stepping it left `state` as it was.
    assert not np.array_equal(copy.get_state(), state)
    copy.set_state(state)
    assert np.array_equal(copy.get_state(), state)


@pytest.mark.parametrize(("name", "plies"), [("tictactoe", 18), ("connect_four", 29)])
def test_positions_from_observations_play_as_the_games(name: str, plies: int) -> None:
    """Rebuilt from what the side to move sees, every position (finished ones too) has the same
    board, mover, end and winner, and plays on with the same rewards; only the history is lost."""
    original = played(name, 64, plies, seed=2)
    assert original.is_over().any() and not original.is_over().all()
    rebuilt = games.make(name, 64)
    rebuilt.set_state(rebuilt.state_from_observation(original.observation()))
    same_games(rebuilt, original)
    legal = original.legal_mask()
    actions = np.where(legal, np.random.default_rng(3).random(legal.shape), -1.0).argmax(1)
    for x, y in zip(original.step(actions), rebuilt.step(actions), strict=True):
        assert np.array_equal(x, y)
    same_games(rebuilt, original)


def test_connect_four_position_from_an_observation_golden() -> None:
    """x: 3, 3, 4; o: 3, 2. o to move, columns 3 and 2 and 4 hold 3, 1 and 1 stones."""
    game = games.make("connect_four", 1)
    for column in (3, 3, 4, 3, 2):
        game.step(np.array([column]))
    state = game.state_from_observation(game.observation())
    rebuilt = games.make("connect_four", 1)
    rebuilt.set_state(state)
    assert rebuilt.to_play().tolist() == [1]
    assert rebuilt._heights.tolist() == [[0, 0, 1, 3, 1, 0, 0]]
    assert rebuilt.history(0) == [-1] * 5
    assert rebuilt.render(0) == game.render(0)


def test_set_state_and_observations_check_their_shapes() -> None:
    game = games.make("tictactoe", 2)
    with pytest.raises(ValueError, match=r"tictactoe state must have shape \(2, 23\)"):
        game.set_state(np.zeros((3, 23), np.int16))
    with pytest.raises(ValueError, match=r"must have shape \[N, 2, 3, 3\]"):
        game.state_from_observation(np.zeros((1, 2, 6, 7), np.int8))
    two_of_mine = np.zeros((1, 2, 3, 3), np.int8)
    two_of_mine[0, 0, 0, :2] = 1
    with pytest.raises(ValueError, match="no tictactoe position"):
        game.state_from_observation(two_of_mine)


def test_games_without_a_rules_model_say_so() -> None:
    class Defaults(GameDefaults):
        name = "nim"

    for call in (
        lambda g: g.get_state(),
        lambda g: g.set_state(np.zeros((1, 1))),
        lambda g: g.state_from_observation(np.zeros((1, 1))),
    ):
        with pytest.raises(NoRulesModel, match="nim has no rules model"):
            call(Defaults())
    pettingzoo = games.make("tictactoe", 1, backend="pettingzoo")
    with pytest.raises(NoRulesModel, match="tictactoe has no rules model"):
        pettingzoo.get_state()
    assert [n for n, s in games.BOARD_GAMES.items() if s.rules_model] == BOARD_GAMES
