"""The game registry: each built-in game's spec, gymnasium ids, unknown names, opponents by name,
`register` for games from outside the package, and the `GameDefaults` members."""

from __future__ import annotations

import numpy as np
import pytest

import games
from games import registry
from games.base import GameDefaults
from games.connect_four import ConnectFour
from games.opponents import AlphaBetaConnectFour, MCTSBot, PerfectTicTacToe, RandomOpponent
from games.registry import GYMNASIUM, GameSpec
from games.tictactoe import TicTacToe

# name: (backends, kernel class, player marks, replays moves, move help, opponents)
BUILT_IN = {
    "tictactoe": (
        ("fast", "pettingzoo"),
        TicTacToe,
        ("x", "o"),
        True,
        registry.tictactoe_move_help,
        "random, perfect, mcts:SIMS",
    ),
    "connect_four": (
        ("fast", "pettingzoo"),
        ConnectFour,
        ("x", "o"),
        True,
        registry.column_move_help,
        "random, alphabeta:DEPTH, mcts:SIMS",
    ),
    "go": (("pettingzoo",), None, None, False, None, "random"),
    "chess": (("pettingzoo",), None, None, False, None, "random"),
}


@pytest.mark.parametrize("name", sorted(BUILT_IN))
def test_spec_of_each_built_in_game(name: str) -> None:
    backends, kernel, marks, replays, move_help, opponents = BUILT_IN[name]
    spec = games.spec(name)
    assert spec is games.lookup(name) is games.BOARD_GAMES[name]
    assert spec.name == name and spec.num_players == 2 and not spec.single_agent
    assert spec.backends == backends
    assert spec.player_marks == marks and spec.replays_moves is replays
    assert spec.move_help is move_help
    assert spec.opponent_help() == opponents
    assert spec.encode_observation is not None  # each reads pettingzoo's observations
    if kernel is None:
        assert spec.kernel is None
    else:
        assert type(spec.kernel(3, seed=0)) is kernel


def test_built_in_names_are_the_board_games() -> None:
    assert sorted(games.BOARD_GAMES) == ["chess", "connect_four", "go", "tictactoe"]


@pytest.mark.parametrize(
    "name", ["CartPole-v1", "Acrobot-v1", "MinAtar/Breakout-v1", "ALE/Pong-v5", "ALE/Anything-v5"]
)
def test_gymnasium_ids_get_the_single_agent_spec(name: str) -> None:
    spec = games.spec(name)
    assert spec is GYMNASIUM and games.lookup(name) is GYMNASIUM
    assert spec.single_agent and spec.num_players == 1 and spec.backends == ("gymnasium",)
    assert spec.kernel is None and spec.opponent_help() == "none"


def test_unknown_names_raise_with_the_known_names() -> None:
    assert games.lookup("checkers") is None and games.lookup("CartPole-v9") is None
    with pytest.raises(ValueError) as error:
        games.spec("checkers")
    message = str(error.value)
    assert message.startswith("unknown game 'checkers'; known: ")
    for name in ("tictactoe", "connect_four", "go", "chess", "CartPole-v1", "ALE/<Game>-v5"):
        assert name in message
    assert "MinAtar/Breakout-v1" in message
    with pytest.raises(ValueError, match="did you mean 'connect_four'"):
        games.spec("connect_for")
    with pytest.raises(ValueError, match="unknown game 'checkers'"):
        games.make("checkers", 1)


def test_opponents_by_name_with_and_without_arguments() -> None:
    ttt, c4 = games.spec("tictactoe"), games.spec("connect_four")
    assert type(ttt.make_opponent("random", seed=1)) is RandomOpponent
    assert type(ttt.make_opponent("perfect")) is PerfectTicTacToe
    assert type(c4.make_opponent("random")) is RandomOpponent
    assert c4.make_opponent("alphabeta").depth == 4  # the default depth
    assert c4.make_opponent("alphabeta:2").depth == 2
    assert isinstance(c4.make_opponent("alphabeta:3", seed=5), AlphaBetaConnectFour)
    bot = ttt.make_opponent("mcts:20")
    assert isinstance(bot, MCTSBot) and bot.sims == 20 and bot.game == "tictactoe"
    assert ttt.make_opponent("mcts").sims == 1000
    assert games.spec("go").make_opponent("random").name == "random"


@pytest.mark.parametrize(
    ("game", "text", "known"),
    [
        ("tictactoe", "alphabeta:2", "random, perfect, mcts:SIMS"),
        ("tictactoe", "random:3", "random, perfect, mcts:SIMS"),  # random takes no argument
        ("tictactoe", "perfect:1", "random, perfect, mcts:SIMS"),
        ("connect_four", "perfect", "random, alphabeta:DEPTH, mcts:SIMS"),
        ("connect_four", "alphabeta:deep", "random, alphabeta:DEPTH, mcts:SIMS"),
        ("chess", "mcts:10", "random"),
        ("CartPole-v1", "random", "none"),
    ],
)
def test_unknown_opponents_raise_with_the_known_ones(game: str, text: str, known: str) -> None:
    spec = games.spec(game)
    with pytest.raises(ValueError) as error:
        spec.make_opponent(text)
    # Gymnasium ids share one spec, named "gymnasium".
    assert str(error.value) == f"unknown opponent {text!r} for {spec.name}; known: {known}"


class Noughts(TicTacToe):
    """Tic-tac-toe under another name: a kernel from outside the registry's table."""

    name = "noughts"


NOUGHTS = GameSpec(
    "noughts",
    num_players=2,
    backends=("fast",),
    kernel=Noughts,
    opponents={"random": registry.random_opponent},
)


def test_register_adds_a_game_that_every_reader_finds(restored_registry) -> None:
    assert games.lookup("noughts") is None
    games.register(NOUGHTS)
    assert games.lookup("noughts") is NOUGHTS and games.spec("noughts") is NOUGHTS
    assert games.BOARD_GAMES["noughts"] is NOUGHTS and "noughts" in registry.known_names()
    game = games.make("noughts", 2, seed=3)
    assert type(game) is Noughts and game.num_envs == 2
    with pytest.raises(ValueError, match="no 'pettingzoo' backend; it has: fast"):
        games.make("noughts", 1, backend="pettingzoo")
    encoder = games.observation_encoder("noughts", (2, 3, 3))
    observation = game.observation()[0]
    assert encoder.game == "noughts" and encoder.encode(observation) is observation
    assert type(NOUGHTS.make_opponent("random")) is RandomOpponent


def test_register_refuses_a_taken_name_and_games_it_cannot_build(restored_registry) -> None:
    games.register(NOUGHTS)
    for name in ("noughts", "tictactoe", "CartPole-v1", "ALE/Pong-v5"):
        with pytest.raises(ValueError, match=f"a game named '{name}' is already registered"):
            games.register(GameSpec(name, num_players=2, backends=("fast",), kernel=Noughts))
    with pytest.raises(ValueError, match="takes two-player games, got num_players = 1"):
        games.register(GameSpec("solo", num_players=1, backends=("fast",), kernel=Noughts))
    with pytest.raises(ValueError, match="built by its numpy kernel"):
        games.register(GameSpec("kernelless", num_players=2, backends=("fast",)))
    with pytest.raises(ValueError, match="built by its numpy kernel"):
        games.register(GameSpec("zoo", num_players=2, backends=("pettingzoo",), kernel=Noughts))
    assert sorted(games.BOARD_GAMES) == ["chess", "connect_four", "go", "noughts", "tictactoe"]


def test_game_defaults_members_on_an_adapter() -> None:
    """The pettingzoo adapter takes every member GameDefaults gives."""
    game = games.make("go", 3, board_size=5)
    assert isinstance(game, GameDefaults)
    assert game.frames_per_step == 1
    assert game.frame_shape == game.observation_shape == (17, 5, 5)
    assert game.frame_dtype == game.observation_dtype
    np.testing.assert_array_equal(game.frame(), game.observation())
    assert game.truncated().tolist() == [False, False, False]
    assert game.action_planes() is None and game.symmetries() == []
