"""The search with the true tic-tac-toe rules as its model finds a win in one and blocks a loss."""

from __future__ import annotations

import numpy as np
import pytest

from muzero.config import SearchConfig
from muzero.search import RecurrentInference, RootInference, search

LINES = [(0, 1, 2), (3, 4, 5), (6, 7, 8), (0, 3, 6), (1, 4, 7), (2, 5, 8), (0, 4, 8), (2, 4, 6)]


def wins(board: np.ndarray, player: int) -> bool:
    return any(all(board[i] == player for i in line) for line in LINES)


class TicTacToeModel:
    """Hidden state = (board from the mover's side: +1 own, -1 opponent's, terminal flag).

    Reward +1 to the mover who completes a line, -1 for a move onto an occupied cell (it ends the
    game, as in pettingzoo), value 0 everywhere; terminal states are absorbing with reward 0.
    """

    def __init__(self, boards: np.ndarray, num_simulations: int) -> None:
        batch = boards.shape[0]
        self.boards = np.zeros((batch, num_simulations + 1, 9), np.int8)
        self.terminal = np.zeros((batch, num_simulations + 1), bool)
        self.boards[:, 0] = boards

    @staticmethod
    def logits(board: np.ndarray, terminal: bool) -> np.ndarray:
        if terminal:
            return np.zeros(9, np.float32)
        return np.where(board == 0, 0.0, -10.0).astype(np.float32)

    def root(self) -> RootInference:
        batch = self.boards.shape[0]
        logits = np.stack([self.logits(self.boards[b, 0], False) for b in range(batch)])
        return RootInference(value=np.zeros(batch, np.float32), prior_logits=logits)

    def __call__(self, parent: np.ndarray, action: np.ndarray, new_node: int) -> RecurrentInference:
        batch = parent.shape[0]
        reward = np.zeros(batch, np.float32)
        logits = np.zeros((batch, 9), np.float32)
        for b in range(batch):
            board = self.boards[b, parent[b]].copy()
            terminal = self.terminal[b, parent[b]]
            if not terminal:
                if board[action[b]] != 0:
                    reward[b], terminal = -1.0, True
                else:
                    board[action[b]] = 1
                    if wins(board, 1):
                        reward[b], terminal = 1.0, True
                    elif np.all(board != 0):
                        terminal = True
                board = -board  # the other player moves next
            self.boards[b, new_node] = board
            self.terminal[b, new_node] = terminal
            logits[b] = self.logits(board, terminal)
        return RecurrentInference(reward, np.zeros(batch, np.float32), logits)


def board(text: str) -> np.ndarray:
    """'X' = the player to move, 'O' = the opponent, '.' = empty; rows top to bottom."""
    cells = [c for c in text if c in "XO."]
    return np.array([{"X": 1, "O": -1, ".": 0}[c] for c in cells], np.int8)


WIN_IN_ONE = board("XX. OO. ...")  # X wins at 2 (and must: O threatens 5)
BLOCK = board("X.. OO. .X.")  # X has no win; O threatens 5
BOTTOM_ROW_WIN = board("O.. .O. X.X")  # X wins at 7; O has no threat (8 is X)


@pytest.mark.parametrize("algorithm", ["puct", "gumbel"])
@pytest.mark.parametrize(
    ("position", "expected"),
    [(WIN_IN_ONE, {2}), (BLOCK, {5}), (BOTTOM_ROW_WIN, {7})],
)
def test_tictactoe_tactics(algorithm: str, position: np.ndarray, expected: set[int]) -> None:
    num_simulations = 200 if algorithm == "puct" else 100
    batch = 4  # several copies: with noise each root explores differently but all must agree
    boards = np.tile(position, (batch, 1))
    model = TicTacToeModel(boards, num_simulations)
    config = SearchConfig(
        algorithm=algorithm, num_simulations=num_simulations, known_bounds_min=-1.0,
        known_bounds_max=1.0,
    )  # fmt: skip
    result = search(
        model.root(), model, boards == 0, config, discount=1.0, two_player=True,
        rng=np.random.default_rng(0), temperature=0.0, add_noise=True,
    )  # fmt: skip
    assert set(result.action.tolist()) <= expected, result.visit_counts
    if expected == {2} or expected == {7}:
        for b in range(batch):
            assert result.q_values[b, next(iter(expected))] == pytest.approx(1.0)


@pytest.mark.parametrize("algorithm", ["puct", "gumbel"])
def test_tictactoe_losing_moves_have_negative_q(algorithm: str) -> None:
    num_simulations = 400
    model = TicTacToeModel(BLOCK[None], num_simulations)
    config = SearchConfig(algorithm=algorithm, num_simulations=num_simulations)
    result = search(
        model.root(), model, BLOCK[None] == 0, config, discount=1.0, two_player=True,
        rng=np.random.default_rng(1), temperature=0.0, add_noise=False,
    )  # fmt: skip
    assert result.action[0] == 5
    visited = result.visit_counts[0] > 0
    losing = visited & (np.arange(9) != 5)
    # Every move but the block lets O win at 5 (Q = -1 once seen); the block is worth more.
    assert np.all(result.q_values[0][losing] < 0.0)
    assert result.q_values[0, 5] > result.q_values[0][losing].max()
