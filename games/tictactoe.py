"""Tic-tac-toe as a vectorised numpy kernel, move-for-move identical to pettingzoo `tictactoe_v3`.

Action numbering (pettingzoo's, checked against its source and docs): action `a` marks square
`a`, and pettingzoo's documented board is column-major::

    0 | 3 | 6
    1 | 4 | 7
    2 | 5 | 8

so `a` sits in display row `a % 3`, display column `a // 3`. Pettingzoo's observation is
`squares.reshape(3, 3)`, i.e. `obs[i, j]` is square `3 * i + j`: its first spatial axis is the
display *column*. We keep that layout exactly (channels-first: `obs[c, i, j]`), so a network
trained here can be fed pettingzoo observations through `encode_observation`. `render` draws the
documented layout. OpenSpiel's `tic_tac_toe` numbers cells row-major (`row * 3 + col`), so the
pettingzoo -> OpenSpiel map is the transpose `(a % 3) * 3 + a // 3` (see `games.opponents`).

Speed at B=256 on this 2-core machine (`python scripts/bench_games.py`: random legal moves,
observation and legal mask read every step, finished games reset, env calls timed; three runs,
shared CPU):
fast backend 1.6-1.8M moves/s, pettingzoo backend 13-18k moves/s. At B=1 the fast kernel is
bound by numpy call overhead (~17k moves/s against pettingzoo's ~11k), so batch the games.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from games.base import ArrayBoardGame, channels_first, line_table
from games.symmetry import Symmetry, dihedral_cell_maps

NUM_SQUARES = 9
# Winning lines in square numbers; the game is symmetric under the transpose, so the same
# set serves either reading of the layout.
LINES: list[tuple[int, int, int]] = [
    (0, 1, 2),
    (3, 4, 5),
    (6, 7, 8),
    (0, 3, 6),
    (1, 4, 7),
    (2, 5, 8),
    (0, 4, 8),
    (2, 4, 6),
]


class TicTacToe(ArrayBoardGame):
    """B tic-tac-toe games in lockstep (`backend="fast"`); player 0 is pettingzoo's player_1."""

    name = "tictactoe"
    num_actions = 9
    rows = 3
    cols = 3
    cell_lines = line_table(LINES, NUM_SQUARES)

    def _legal_all(self) -> np.ndarray:
        return self._board[:, :NUM_SQUARES] == 0

    def symmetries(self) -> list[Symmetry]:
        """The 8 dihedral symmetries; action a is cell obs[:, a // 3, a % 3]: both maps agree."""
        return [(m, m) for m in dihedral_cell_maps(3)]

    def action_planes(self) -> np.ndarray:
        """Return [9, 1, 3, 3]: a 1 on the square the action marks, as the paper's Go."""
        return np.eye(NUM_SQUARES, dtype=np.float32).reshape(NUM_SQUARES, 1, 3, 3)

    def _target_cells(self, idx: np.ndarray, act: np.ndarray) -> np.ndarray:
        return np.where(self._board[idx, act] == 0, act, -1)

    def _render_rows(self, grid: np.ndarray) -> list[str]:
        # grid[i, j] is square 3i + j, i.e. display column i: transpose to display rows.
        return [" ".join(".xo"[v] for v in row) for row in grid.T]


def encode_observation(raw: np.ndarray) -> np.ndarray:
    """Turn pettingzoo's [..., 3, 3, 2] observation into our [..., 2, 3, 3] int8 one."""
    return channels_first(raw, (3, 3, 2), np.dtype(np.int8))


def board_from_history(history: Sequence[int]) -> tuple[int, ...]:
    """Return the 9 squares (0 empty, 1 first player, 2 second) after playing `history`."""
    squares = [0] * NUM_SQUARES
    for ply, a in enumerate(history):
        if not 0 <= a < NUM_SQUARES or squares[a]:
            raise ValueError(f"illegal tic-tac-toe history {list(history)} at ply {ply}")
        squares[a] = 1 + ply % 2
    return tuple(squares)


def square_winner(squares: Sequence[int]) -> int:
    """Return 0 or 1 for the player with a line on `squares`, else -1."""
    for a, b, c in LINES:
        if squares[a] and squares[a] == squares[b] == squares[c]:
            return squares[a] - 1
    return -1


def encode_board(squares: Sequence[int]) -> tuple[np.ndarray, np.ndarray, int]:
    """Return (observation [2, 3, 3] int8, legal mask [9] bool, to_play) of a square tuple.

    The observation is the one `TicTacToe.observation()` gives for that position, so a network
    can be scored on positions that were never played (e.g. every reachable position).
    """
    sq = np.asarray(squares, dtype=np.int8)
    to_play = int((sq == 1).sum() > (sq == 2).sum())
    mine = to_play + 1
    obs = np.stack([sq == mine, (sq != 0) & (sq != mine)]).astype(np.int8).reshape(2, 3, 3)
    over = square_winner(squares) >= 0 or bool((sq != 0).all())
    legal = (sq == 0) & (not over)
    return obs, legal, to_play
