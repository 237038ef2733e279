"""Evaluation: a searching agent against fixed opponents, batched over games.

The agent acts greedily (temperature 0, no root noise); each of the B games of a vector game is an
independent match, and every game where the agent is to move joins one batched search.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from games.base import BoardVectorGame
from games.opponents import (
    AlphaBetaConnectFour,
    MCTSBot,
    Opponent,
    PerfectTicTacToe,
    RandomOpponent,
)
from muzero.inference import NetworkSearch

OPPONENTS = "random, perfect (tictactoe), alphabeta:DEPTH (connect_four), mcts:SIMS"


def make_opponent(spec: str, game: str, seed: int = 0) -> Opponent:
    """An opponent from its name: random, perfect, alphabeta:DEPTH or mcts:SIMS."""
    name, _, arg = spec.partition(":")
    try:
        if name == "random" and not arg:
            return RandomOpponent(seed)
        if name == "perfect" and not arg and game == "tictactoe":
            return PerfectTicTacToe(seed)
        if name == "alphabeta" and game == "connect_four":
            return AlphaBetaConnectFour(int(arg or 4), seed)
        if name == "mcts" and game in ("tictactoe", "connect_four"):
            return MCTSBot(game, int(arg or 1000), seed)
    except ValueError:
        pass
    raise ValueError(f"unknown opponent {spec!r} for {game}; known: {OPPONENTS}")


@dataclass
class MatchResult:
    """Wins, draws and losses of the agent in one seat."""

    wins: int
    draws: int
    losses: int

    @property
    def games(self) -> int:
        """Number of games played."""
        return self.wins + self.draws + self.losses

    @property
    def score(self) -> float:
        """Mean score with a draw as one half."""
        return (self.wins + 0.5 * self.draws) / max(self.games, 1)


def play_against(
    search: NetworkSearch,
    game: BoardVectorGame,
    opponent: Opponent,
    agent_seat: int,
    rng: np.random.Generator,
    num_simulations: int | None = None,
) -> MatchResult:
    """Play one game in each of the B games of `game`, the agent in `agent_seat` (0 moves first)."""
    game.reset()
    outcome = np.zeros(game.num_envs, np.float32)
    while not game.is_over().all():
        to_play, legal = game.to_play(), game.legal_mask()
        live = legal.any(1)
        mine = live & (to_play == agent_seat)
        actions = np.zeros(game.num_envs, np.int64)
        if mine.any():
            result = search.run(
                game.observation()[mine],
                legal[mine],
                rng,
                temperature=0.0,
                add_noise=False,
                num_simulations=num_simulations,
            )
            actions[mine] = result.action
        for i in np.flatnonzero(live & ~mine):
            actions[i] = opponent.select(game.history(int(i)), legal[i])
        reward, done = game.step(actions)
        outcome[done] = np.where(to_play == agent_seat, reward, -reward)[done]
    return MatchResult(
        wins=int((outcome > 0).sum()),
        draws=int((outcome == 0).sum()),
        losses=int((outcome < 0).sum()),
    )


def evaluate_both_seats(
    search: NetworkSearch,
    game: BoardVectorGame,
    opponent: Opponent,
    rng: np.random.Generator,
    num_simulations: int | None = None,
) -> dict[str, float]:
    """Play B games in each seat; wins, draws, losses per seat and the mean score."""
    out: dict[str, float] = {}
    total = 0.0
    for seat, label in ((0, "first"), (1, "second")):
        r = play_against(search, game, opponent, seat, rng, num_simulations)
        out |= {f"{label}_wins": r.wins, f"{label}_draws": r.draws, f"{label}_losses": r.losses}
        total += r.score
    out["score"] = total / 2
    return out


def tictactoe_optimal_move_rate(
    search: NetworkSearch, rng: np.random.Generator, num_simulations: int | None = None
) -> float:
    """Share of the 4520 reachable non-terminal tic-tac-toe positions where the agent's move keeps
    the game-theoretic value."""
    from games.opponents import tictactoe_solution
    from games.tictactoe import encode_board

    table = tictactoe_solution()
    positions = [(sq, info) for sq, info in table.items() if not info.terminal]
    encoded = [encode_board(sq) for sq, _ in positions]
    observation = np.stack([e[0] for e in encoded])
    legal = np.stack([e[1] for e in encoded])
    result = search.run(
        observation, legal, rng, temperature=0.0, add_noise=False, num_simulations=num_simulations
    )
    good = [
        int(a) in info.optimal_moves for a, (_, info) in zip(result.action, positions, strict=True)
    ]
    return float(np.mean(good))


def evaluate_episodes(
    search: NetworkSearch,
    game,
    episodes: int,
    rng: np.random.Generator,
    num_simulations: int | None = None,
) -> np.ndarray:
    """Undiscounted returns [episodes] of greedy search (no noise) in a single-agent game.

    The B games of `game` run in lockstep; a game that finishes starts another episode while
    fewer than `episodes` have started, so every episode counted ran to its end (short ones are
    not over-represented).
    """
    game.reset()
    batch = game.num_envs
    started = min(batch, episodes)
    active = np.zeros(batch, bool)
    active[:started] = True
    totals = np.zeros(batch, np.float64)
    returns: list[float] = []
    while active.any():
        legal = game.legal_mask()
        actions = np.zeros(batch, np.int64)
        rows = np.flatnonzero(active)
        result = search.run(
            game.observation()[rows],
            legal[rows],
            rng,
            temperature=0.0,
            add_noise=False,
            num_simulations=num_simulations,
        )
        actions[rows] = result.action
        reward, done = game.step(actions)
        totals[rows] += reward[rows]
        ended = np.flatnonzero(done & active)
        returns += totals[ended].tolist()
        totals[ended] = 0.0
        again = np.zeros(batch, bool)
        for i in ended:
            if started < episodes:
                again[i] = True
                started += 1
            else:
                active[i] = False
        if again.any():
            game.reset(mask=again)
    return np.asarray(returns[:episodes], np.float64)
