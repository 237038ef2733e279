"""Baseline opponents: exact tic-tac-toe solution, alpha-beta, OpenSpiel MCTS and action maps."""

from __future__ import annotations

import numpy as np
import pytest

import games
from games import connect_four, tictactoe
from games.opponents import (
    AlphaBetaConnectFour,
    MCTSBot,
    Opponent,
    PerfectTicTacToe,
    RandomOpponent,
    bitboard_from_history,
    play_match,
    select_batch,
    spiel_state,
    tictactoe_solution,
)


def _both_seats(name: str, a: Opponent, b: Opponent, games_per_seat: int) -> np.ndarray:
    """Outcomes from `a`'s view: first `games_per_seat` with `a` first, then with `a` second."""
    game = games.make(name, games_per_seat)
    return np.concatenate([play_match(game, a, b), -play_match(game, b, a)])


def test_value_table_counts_and_known_values() -> None:
    """5478 reachable positions, 4520 non-terminal, 958 terminal; the empty board is a draw."""
    table = tictactoe_solution()
    assert len(table) == 5478
    assert sum(not v.terminal for v in table.values()) == 4520
    assert sum(v.terminal for v in table.values()) == 958
    empty = table[(0,) * 9]
    assert empty.value == 0 and empty.optimal_moves == frozenset(range(9)) and empty.to_play == 0
    # x on 0, 1 and o on 3, 4, x to move: only square 2 wins (the line 0, 1, 2).
    pos = table[tictactoe.board_from_history([0, 3, 1, 4])]
    assert pos.value == 1 and pos.optimal_moves == {2}
    # o to move must block square 2 or lose.
    pos = table[tictactoe.board_from_history([0, 4, 1])]
    assert pos.value == 0 and pos.optimal_moves == {2} and pos.to_play == 1
    for squares, v in table.items():
        _, legal, to_play = tictactoe.encode_board(squares)
        assert to_play == v.to_play
        assert legal.any() != v.terminal
        assert v.optimal_moves <= set(np.flatnonzero(legal).tolist())


def test_value_table_agrees_with_openspiel_minimax() -> None:
    """Values match OpenSpiel's alpha-beta on positions reached through our action map."""
    import pyspiel
    from open_spiel.python.algorithms.minimax import alpha_beta_search

    spiel_game = pyspiel.load_game("tic_tac_toe")
    table = tictactoe_solution()
    rng = np.random.default_rng(0)
    for _ in range(40):
        history: list[int] = []
        depth = int(rng.integers(3, 7))
        while len(history) < depth:
            squares = tictactoe.board_from_history(history)
            if table[squares].terminal:
                break
            history.append(int(rng.choice([a for a in range(9) if not squares[a]])))
        entry = table[tictactoe.board_from_history(history)]
        state = spiel_state("tictactoe", history)
        if state.is_terminal():
            assert entry.terminal
            continue
        value, _ = alpha_beta_search(
            spiel_game, state=state, maximizing_player_id=state.current_player()
        )
        assert value == entry.value


@pytest.mark.parametrize("name", ["tictactoe", "connect_four"])
def test_openspiel_action_map(name: str) -> None:
    """Replaying our moves on OpenSpiel gives the same board, legal moves and outcome."""
    rng = np.random.default_rng(3)
    game = games.make(name, 1)
    for _ in range(30):
        game.reset()
        outcome = 0.0
        while not game.is_over()[0]:
            mask = game.legal_mask()[0]
            state = spiel_state(name, game.history(0))
            # OpenSpiel prints its board top row first with x/o/. as our render does.
            ours = [row.replace(" ", "") for row in game.render(0).splitlines()]
            assert str(state).split() == ours[: len(str(state).split())]
            spiel_legal = np.zeros(game.num_actions, dtype=bool)
            to_ours = (lambda a: (a % 3) * 3 + a // 3) if name == "tictactoe" else (lambda a: a)
            spiel_legal[[to_ours(a) for a in state.legal_actions()]] = True
            assert np.array_equal(spiel_legal, mask)
            mover = game.to_play()[0]
            reward, _ = game.step(np.array([rng.choice(np.flatnonzero(mask))]))
            outcome = reward[0] if mover == 0 else -reward[0]
        state = spiel_state(name, game.history(0))
        assert state.is_terminal() and state.returns()[0] == outcome


def test_random_opponent_plays_legal_moves() -> None:
    """RandomOpponent only picks legal moves and covers all of them."""
    opp = RandomOpponent(seed=0)
    mask = np.array([0, 1, 0, 1, 1, 0, 0], dtype=bool)
    picks = {opp.select([], mask) for _ in range(100)}
    assert picks == {1, 3, 4}
    with pytest.raises(ValueError, match="no legal action"):
        opp.select([], np.zeros(7, dtype=bool))
    game = games.make("connect_four", 8)
    assert all(game.legal_mask()[i, a] for i, a in enumerate(select_batch(opp, game)))


def test_perfect_never_loses_to_random_and_draws_itself() -> None:
    """Perfect play: no losses against random (both seats), only draws against itself."""
    perfect, rnd = PerfectTicTacToe(seed=1), RandomOpponent(seed=2)
    vs_random = _both_seats("tictactoe", perfect, rnd, 200)
    assert (vs_random >= 0).all()
    assert (vs_random > 0).mean() > 0.8
    assert (_both_seats("tictactoe", perfect, PerfectTicTacToe(seed=3), 50) == 0).all()


def test_perfect_picks_among_all_optimal_moves() -> None:
    """The choice is uniform over the optimal set, not the first optimal move."""
    perfect = PerfectTicTacToe(seed=0)
    picks = {perfect.select([], np.ones(9, dtype=bool)) for _ in range(200)}
    assert picks == set(range(9))
    assert (
        perfect.select(
            [0, 3, 1, 4], tictactoe.encode_board(tictactoe.board_from_history([0, 3, 1, 4]))[1]
        )
        == 2
    )


def test_mcts_bot_tictactoe_cannot_beat_perfect() -> None:
    """OpenSpiel MCTS plays legal tic-tac-toe moves; perfect play never loses to it."""
    outcomes = _both_seats("tictactoe", PerfectTicTacToe(seed=0), MCTSBot("tictactoe", 200), 10)
    assert (outcomes >= 0).all()


def test_mcts_bot_beats_random_at_connect_four() -> None:
    """MCTS with 200 simulations wins most connect-four games against random, both seats."""
    outcomes = _both_seats(
        "connect_four", MCTSBot("connect_four", 200, seed=0), RandomOpponent(1), 10
    )
    assert (outcomes > 0).mean() >= 0.8


def test_alphabeta_beats_random_and_sees_tactics() -> None:
    """Alpha-beta wins against random, takes a win in one and blocks a loss in one."""
    ab = AlphaBetaConnectFour(depth=3, seed=0)
    outcomes = _both_seats("connect_four", ab, RandomOpponent(1), 10)
    assert (outcomes > 0).mean() >= 0.9
    full = np.ones(7, dtype=bool)
    # x has three in column 0 and is to move: play 0.
    assert ab.select([0, 1, 0, 1, 0, 2], full) == 0
    # x threatens column 0; o to move must block it.
    assert ab.select([0, 1, 0, 1, 0], full) == 0
    # A double threat on the bottom row (columns 1 and 5) is found at depth 3.
    assert ab.select([2, 2, 3, 3], full) in {1, 4}
    with pytest.raises(ValueError, match="depth"):
        AlphaBetaConnectFour(depth=0)


def test_alphabeta_deeper_beats_shallower() -> None:
    """Depth 4 scores well against depth 1 over both seats."""
    outcomes = _both_seats(
        "connect_four", AlphaBetaConnectFour(4, seed=0), AlphaBetaConnectFour(1, seed=1), 6
    )
    assert outcomes.mean() > 0.3


def test_bitboard_matches_board() -> None:
    """The alpha-beta bitboard holds the same stones as the numpy board, and flags fours."""
    from games.opponents import _has_four

    rng = np.random.default_rng(0)
    game = games.make("connect_four", 1)
    for _ in range(20):
        game.reset()
        while not game.is_over()[0]:
            history = game.history(0)
            cur, mask = bitboard_from_history(history)
            board = connect_four.board_from_history(history)
            mover_piece = 1 + len(history) % 2
            for r in range(6):
                for c in range(7):
                    bit = 1 << (7 * c + (5 - r))
                    assert bool(mask & bit) == (board[r, c] != 0)
                    assert bool(cur & bit) == (board[r, c] == mover_piece)
            _, done = game.step(np.array([rng.choice(np.flatnonzero(game.legal_mask()[0]))]))
        cur, mask = bitboard_from_history(game.history(0))
        assert _has_four(cur ^ mask) == (game.winner()[0] >= 0)
