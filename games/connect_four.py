"""Connect four as a vectorised numpy kernel, move-for-move identical to pettingzoo
`connect_four_v3`.

Layout (pettingzoo's, checked against its source): 6 rows x 7 columns, row 0 at the top; action
`c` drops a stone into column `c` (0 = leftmost), which lands on the lowest empty row. The
observation `obs[c, r, col]` keeps that orientation (plane 0 the mover's stones). OpenSpiel's
`connect_four` numbers its actions the same way (column, 0 = leftmost) and prints the top row
first, so the pettingzoo -> OpenSpiel action map is the identity.

Speed at B=256 on this 2-core machine (`python scripts/bench_games.py`: random legal moves,
observation and legal mask read every step, finished games reset, env calls timed; three runs,
shared CPU):
fast backend 1.0-1.3M moves/s, pettingzoo backend 8-12k moves/s (B=1: ~15k against ~9.5k).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from games.base import ArrayBoardGame, channels_first, line_table
from games.symmetry import Symmetry, identity, mirror_columns

ROWS = 6
COLS = 7


def _windows() -> list[tuple[int, ...]]:
    """Every run of 4 cells in a row, column or diagonal, as flat row-major cell indices."""
    out = []
    for r in range(ROWS):
        for c in range(COLS):
            for dr, dc in ((0, 1), (1, 0), (1, 1), (-1, 1)):
                cells = [(r + k * dr, c + k * dc) for k in range(4)]
                if all(0 <= rr < ROWS and 0 <= cc < COLS for rr, cc in cells):
                    out.append(tuple(rr * COLS + cc for rr, cc in cells))
    return out


WINDOWS: list[tuple[int, ...]] = _windows()


class ConnectFour(ArrayBoardGame):
    """B connect-four games in lockstep (`backend="fast"`); player 0 is pettingzoo's player_0."""

    name = "connect_four"
    num_actions = COLS
    rows = ROWS
    cols = COLS
    cell_lines = line_table(WINDOWS, ROWS * COLS)
    state_fields = (*ArrayBoardGame.state_fields, "_heights")

    def __init__(self, num_envs: int, seed: int = 0) -> None:
        """Create `num_envs` empty boards."""
        super().__init__(num_envs, seed)
        self._heights = np.zeros((num_envs, COLS), dtype=np.int64)

    def _reset_extra(self, mask: np.ndarray) -> None:
        self._heights[mask] = 0

    def _derive_extra(self) -> None:
        board = self._board[:, : ROWS * COLS].reshape(self.num_envs, ROWS, COLS)
        self._heights[:] = (board != 0).sum(1)

    def symmetries(self) -> list[Symmetry]:
        """Identity and the left-right mirror (actions are columns)."""
        return [
            identity(self.rows * self.cols, self.num_actions),
            mirror_columns(self.rows, self.cols),
        ]

    def action_planes(self) -> np.ndarray:
        """Return [7, 1, 6, 7]: 1s down the column the action drops into.

        The column, not the landing cell: the landing row is the dynamics' to work out, and the
        action must mean the same in every position.
        """
        planes = np.zeros((COLS, 1, ROWS, COLS), dtype=np.float32)
        planes[np.arange(COLS), 0, :, np.arange(COLS)] = 1.0
        return planes

    def _legal_all(self) -> np.ndarray:
        return self._heights < ROWS

    def _target_cells(self, idx: np.ndarray, act: np.ndarray) -> np.ndarray:
        h = self._heights[idx, act]
        return np.where(h < ROWS, (ROWS - 1 - h) * COLS + act, -1)

    def _after_place(self, idx: np.ndarray, act: np.ndarray) -> None:
        self._heights[idx, act] += 1

    def _render_rows(self, grid: np.ndarray) -> list[str]:
        return [" ".join(".xo"[v] for v in row) for row in grid] + [
            " ".join(str(c) for c in range(COLS))
        ]


def encode_observation(raw: np.ndarray) -> np.ndarray:
    """Turn pettingzoo's [..., 6, 7, 2] observation into our [..., 2, 6, 7] int8 one."""
    return channels_first(raw, (ROWS, COLS, 2), np.dtype(np.int8))


def board_from_history(history: Sequence[int]) -> np.ndarray:
    """Return the [6, 7] int8 board (0 empty, 1 first player, 2 second) after `history`."""
    board = np.zeros((ROWS, COLS), dtype=np.int8)
    heights = [0] * COLS
    for ply, c in enumerate(history):
        if not 0 <= c < COLS or heights[c] >= ROWS:
            raise ValueError(f"illegal connect-four history {list(history)} at ply {ply}")
        board[ROWS - 1 - heights[c], c] = 1 + ply % 2
        heights[c] += 1
    return board
