"""Baseline opponents for the board games.

Every opponent has one method, `select(history, legal_mask) -> int`:

- `history` is the list of actions played since the start of the game, in pettingzoo's action
  numbering (which is also ours, for both backends); its length says whose turn it is.
- `legal_mask` is the [A] bool legal-action mask of the position (`VectorGame.legal_mask()[i]`).
- It returns one legal action. Opponents keep no per-game state, so one instance can serve any
  number of games and either seat; randomness comes from the seed given at construction.

`select_batch(opponent, game)` applies an opponent to every live game of a `BoardVectorGame`, and
`play_match(game, first, second)` plays one game between two opponents in each of its B games.

Opponents: `RandomOpponent` (any game), `PerfectTicTacToe` (exact minimax), and
`AlphaBetaConnectFour(depth)` and `MCTSBot(game, sims)` (OpenSpiel's C++ MCTS) for tic-tac-toe and
connect four. `tictactoe_solution()` gives the game-theoretic value and the optimal moves of
every reachable tic-tac-toe position, for an optimal-move-rate benchmark.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Mapping, Sequence
from types import MappingProxyType
from typing import TYPE_CHECKING, NamedTuple, Protocol, runtime_checkable

import numpy as np

from games.base import BoardVectorGame
from games.tictactoe import board_from_history, square_winner

if TYPE_CHECKING:
    import pyspiel


@runtime_checkable
class Opponent(Protocol):
    """Picks a move for one game from its action history and legal mask."""

    name: str

    def select(self, history: Sequence[int], legal_mask: np.ndarray) -> int:
        """Return a legal action for the position reached by `history`."""
        ...


def select_batch(opponent: Opponent, game: BoardVectorGame) -> np.ndarray:
    """Return [B] int64 actions of `opponent` for every live game (0 for finished ones)."""
    mask = game.legal_mask()
    actions = np.zeros(mask.shape[0], dtype=np.int64)
    for i in np.flatnonzero(mask.any(1)):
        actions[i] = opponent.select(game.history(int(i)), mask[i])
    return actions


def play_match(game: BoardVectorGame, first: Opponent, second: Opponent) -> np.ndarray:
    """Play one game in each of the B games of a reset `BoardVectorGame`: `first` moves first.

    Returns [B] float32 outcomes from the first player's view (+1 win, 0 draw, -1 loss).
    """
    game.reset()
    players = (first, second)
    outcome = np.zeros(game.num_envs, dtype=np.float32)
    while not game.is_over().all():
        to_play = game.to_play()
        mask = game.legal_mask()
        actions = np.zeros(mask.shape[0], dtype=np.int64)
        for i in np.flatnonzero(mask.any(1)):
            hist = game.history(int(i))
            actions[i] = players[to_play[i]].select(hist, mask[i])
        reward, done = game.step(actions)
        # The reward belongs to the mover; turn it to the first player's view.
        outcome[done] = np.where(to_play == 0, reward, -reward)[done]
    return outcome


def _legal_actions(legal_mask: np.ndarray) -> np.ndarray:
    legal = np.flatnonzero(np.asarray(legal_mask, dtype=bool))
    if legal.size == 0:
        raise ValueError("no legal action: the game is over")
    return legal


class RandomOpponent:
    """Plays a uniformly random legal move (any game)."""

    name = "random"

    def __init__(self, seed: int = 0) -> None:
        """Seed the move choice."""
        self._rng = np.random.default_rng(seed)

    def select(self, history: Sequence[int], legal_mask: np.ndarray) -> int:
        """Return a uniformly random legal action."""
        return int(self._rng.choice(_legal_actions(legal_mask)))


# Tic-tac-toe: exact solution.


class PositionValue(NamedTuple):
    """The game-theoretic facts of one tic-tac-toe position."""

    value: int  # from the side to move: +1 win, 0 draw, -1 loss (terminal: its outcome)
    optimal_moves: frozenset[int]  # moves that keep `value`; empty at a terminal position
    to_play: int  # 0 for the first player
    terminal: bool


Squares = tuple[int, ...]


@functools.cache
def tictactoe_solution() -> Mapping[Squares, PositionValue]:
    """Return the value and optimal moves of every position reachable from the empty board.

    Keys are 9-tuples of squares in pettingzoo's numbering (0 empty, 1 first player, 2 second),
    as `games.tictactoe.board_from_history` builds them and `games.tictactoe.encode_board`
    turns into observations. There are 5478 positions, 4520 of them non-terminal.
    """
    table: dict[Squares, PositionValue] = {}

    def solve(sq: Squares) -> int:
        known = table.get(sq)
        if known is not None:
            return known.value
        filled = sum(1 for s in sq if s)
        to_play = filled % 2
        if square_winner(sq) >= 0:
            # Only the player who just moved can have a line.
            table[sq] = PositionValue(-1, frozenset(), to_play, True)
            return -1
        if filled == 9:
            table[sq] = PositionValue(0, frozenset(), to_play, True)
            return 0
        child_values = {}
        for a in range(9):
            if not sq[a]:
                child = sq[:a] + (to_play + 1,) + sq[a + 1 :]
                child_values[a] = -solve(child)
        best = max(child_values.values())
        best_moves = frozenset(a for a, v in child_values.items() if v == best)
        table[sq] = PositionValue(best, best_moves, to_play, False)
        return best

    solve((0,) * 9)
    # Cached for the process, so hand out a read-only view.
    return MappingProxyType(table)


class PerfectTicTacToe:
    """Exact minimax tic-tac-toe: a uniformly random choice among the optimal moves."""

    name = "perfect"

    def __init__(self, seed: int = 0) -> None:
        """Seed the choice among equally good moves; the solution is computed once per process."""
        self._rng = np.random.default_rng(seed)
        self._table = tictactoe_solution()

    def optimal_moves(self, history: Sequence[int]) -> frozenset[int]:
        """Return the optimal moves after `history`."""
        return self._table[board_from_history(history)].optimal_moves

    def select(self, history: Sequence[int], legal_mask: np.ndarray) -> int:
        """Return a uniformly random optimal move."""
        legal = set(_legal_actions(legal_mask).tolist())
        best = sorted(self.optimal_moves(history))
        if not set(best) <= legal:
            raise ValueError(f"legal mask {legal} disagrees with the history {list(history)}")
        return int(self._rng.choice(best))


# Connect four: depth-limited negamax over bitboards.
#
# Bitboard layout: column c owns bits 7c .. 7c + 5 (bottom row first) and bit 7c + 6 stays empty
# so that shifts never carry a line from one column into the next. `mask` holds all stones and
# `cur` those of the side to move.

_H = 7
_BOTTOM = sum(1 << (_H * c) for c in range(7))
_BOARD = _BOTTOM * ((1 << 6) - 1)
_CENTRE_ORDER = (3, 2, 4, 1, 5, 0, 6)
_WIN = 1_000_000


def _top(col: int) -> int:
    return 1 << (_H * col + 5)


def _has_four(pos: int) -> bool:
    for s in (1, _H, _H - 1, _H + 1):
        m = pos & (pos >> s)
        if m & (m >> (2 * s)):
            return True
    return False


def _threat_cells(pos: int, mask: int) -> int:
    """Empty cells that would complete a four for the stones `pos`."""
    r = (pos << 1) & (pos << 2) & (pos << 3)
    for s in (_H, _H - 1, _H + 1):
        p = (pos << s) & (pos << (2 * s))
        r |= p & (pos << (3 * s))
        r |= p & (pos >> s)
        p = (pos >> s) & (pos >> (2 * s))
        r |= p & (pos << s)
        r |= p & (pos >> (3 * s))
    return r & (_BOARD ^ mask)


_CENTRE = 0b111111 << (_H * 3)


def _heuristic(cur: int, mask: int) -> int:
    """Score for the side to move: open threat cells and centre-column stones, both signed."""
    opp = cur ^ mask
    threats = _threat_cells(cur, mask).bit_count() - _threat_cells(opp, mask).bit_count()
    centre = (cur & _CENTRE).bit_count() - (opp & _CENTRE).bit_count()
    return 4 * threats + centre


def bitboard_from_history(history: Sequence[int]) -> tuple[int, int]:
    """Return (stones of the side to move, all stones) after the connect-four `history`."""
    cur, mask = 0, 0
    for ply, col in enumerate(history):
        if not 0 <= col < 7 or mask & _top(col):
            raise ValueError(f"illegal connect-four history {list(history)} at ply {ply}")
        cur ^= mask
        mask |= mask + (1 << (_H * col))
    return cur, mask


def _play(cur: int, mask: int, col: int) -> tuple[int, int]:
    return cur ^ mask, mask | (mask + (1 << (_H * col)))


class AlphaBetaConnectFour:
    """Depth-limited negamax with alpha-beta pruning and a threat-counting heuristic.

    `depth` is in plies including the move being chosen (depth 1 looks one move ahead). Wins
    found within the horizon score `1e6 - plies`, so quicker wins and slower losses are
    preferred; ties between equally scored moves are broken uniformly at random.
    """

    def __init__(self, depth: int = 4, seed: int = 0) -> None:
        """Set the search depth in plies (>= 1) and seed the tie-break."""
        if depth < 1:
            raise ValueError(f"depth must be at least 1, got {depth}")
        self.depth = depth
        self.name = f"alphabeta{depth}"
        self._rng = np.random.default_rng(seed)

    def _negamax(self, cur: int, mask: int, depth: int, alpha: int, beta: int, ply: int) -> int:
        if ply == 42:
            return 0
        possible = (mask + _BOTTOM) & _BOARD
        if _threat_cells(cur, mask) & possible:
            return _WIN - (ply + 1)
        if depth == 0:
            return _heuristic(cur, mask)
        best = -_WIN * 2
        for col in _CENTRE_ORDER:
            if mask & _top(col):
                continue
            cur2, mask2 = _play(cur, mask, col)
            v = -self._negamax(cur2, mask2, depth - 1, -beta, -alpha, ply + 1)
            if v > best:
                best = v
            if v > alpha:
                alpha = v
            if alpha >= beta:
                break
        return best

    def scores(self, history: Sequence[int], legal_mask: np.ndarray) -> dict[int, int]:
        """Return {legal move: its score} where every score tied with the best is exact."""
        cur, mask = bitboard_from_history(history)
        ply = len(history)
        out: dict[int, int] = {}
        best = -_WIN * 2
        for col in sorted(_legal_actions(legal_mask).tolist(), key=_CENTRE_ORDER.index):
            cur2, mask2 = _play(cur, mask, col)
            if _has_four(mask2 ^ cur2):
                v = _WIN - (ply + 1)
            else:
                # Integer scores: a window just below the best keeps ties exact and prunes the rest.
                v = -self._negamax(cur2, mask2, self.depth - 1, -_WIN * 2, -(best - 1), ply + 1)
            out[col] = v
            best = max(best, v)
        return out

    def select(self, history: Sequence[int], legal_mask: np.ndarray) -> int:
        """Return a best-scoring move, ties broken at random."""
        scores = self.scores(history, legal_mask)
        best = max(scores.values())
        return int(self._rng.choice(sorted(a for a, v in scores.items() if v == best)))


# OpenSpiel MCTS.


def _tictactoe_to_spiel(a: int) -> int:
    # pettingzoo square a is display row a % 3, column a // 3; OpenSpiel numbers row * 3 + col.
    return (a % 3) * 3 + a // 3


def _identity(a: int) -> int:
    return a


# our name -> (OpenSpiel name, ours -> OpenSpiel action, OpenSpiel -> ours); the transpose is
# its own inverse.
_SPIEL_GAMES: dict[str, tuple[str, Callable[[int], int], Callable[[int], int]]] = {
    "tictactoe": ("tic_tac_toe", _tictactoe_to_spiel, _tictactoe_to_spiel),
    "connect_four": ("connect_four", _identity, _identity),
}


def spiel_state(game: str, history: Sequence[int]) -> pyspiel.State:
    """Return the OpenSpiel state reached by our `history` of `game` (tictactoe, connect_four)."""
    import pyspiel

    spiel_name, to_spiel, _ = _SPIEL_GAMES[game]
    state = pyspiel.load_game(spiel_name).new_initial_state()
    for a in history:
        state.apply_action(to_spiel(int(a)))
    return state


class MCTSBot:
    """OpenSpiel's C++ MCTS bot (UCT c=2, random rollouts, solver on) for tictactoe/connect_four.

    The position is rebuilt by replaying the history on an OpenSpiel state, with pettingzoo
    actions mapped to OpenSpiel's numbering (identity for connect four, the transpose for
    tic-tac-toe).
    """

    def __init__(self, game: str, sims: int = 1000, seed: int = 0) -> None:
        """Build the bot for `game` with `sims` simulations per move."""
        import pyspiel

        if game not in _SPIEL_GAMES:
            raise ValueError(f"MCTSBot supports {sorted(_SPIEL_GAMES)}, got {game!r}")
        spiel_name, self._to_spiel, self._from_spiel = _SPIEL_GAMES[game]
        self.game = game
        self.sims = sims
        self.name = f"mcts{sims}"
        self._spiel_game = pyspiel.load_game(spiel_name)
        evaluator = pyspiel.RandomRolloutEvaluator(1, seed)
        # Keep the evaluator alive as long as the bot that points at it.
        self._evaluator = evaluator
        self._bot = pyspiel.MCTSBot(self._spiel_game, evaluator, 2.0, sims, 1000, True, seed, False)

    def select(self, history: Sequence[int], legal_mask: np.ndarray) -> int:
        """Return the bot's move after `history`."""
        state = self._spiel_game.new_initial_state()
        for a in history:
            state.apply_action(self._to_spiel(int(a)))
        action = int(self._from_spiel(self._bot.step(state)))
        if not legal_mask[action]:
            raise ValueError(f"OpenSpiel chose {action}, illegal under mask {legal_mask}")
        return action
