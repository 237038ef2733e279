"""Evaluation: a searching agent against fixed opponents, batched over games.

A match is B games stepped in lockstep; a `Player` picks actions for the games where it is to
move, so a network's search runs once per ply over all of them. Every game draws its randomness
from its own seed (the match seed and its index), so games are independent of each other and a
match is reproducible from its seed.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

import games
from games.base import BoardVectorGame
from games.opponents import (
    Opponent,
)
from muzero.evaluation.stats import wilson_interval
from muzero.networks.inference import NetworkSearch


def make_opponent(spec: str, game: str, seed: int = 0) -> Opponent:
    """An opponent of `game` from its name, e.g. random, perfect, alphabeta:DEPTH or mcts:SIMS."""
    return games.spec(game).make_opponent(spec, seed)


def game_seed(seed: int, *key: int) -> int:
    """A 31-bit seed for one game of a match: games are independent and reproducible."""
    # 31 bits: OpenSpiel's bots take a signed int.
    return int(np.random.SeedSequence([seed, *key]).generate_state(1)[0] >> 1)


class Player(Protocol):
    """One side of a batch of matches: picks actions for the games where it is to move."""

    name: str

    def reset(self, num_games: int, seed: int) -> None:
        """Prepare for `num_games` new games; game i draws its randomness from (seed, i)."""
        ...

    def select(self, game: BoardVectorGame, indices: np.ndarray) -> np.ndarray:
        """Return actions [len(indices)] for the games `indices` [N] of `game`."""
        ...


class SearchPlayer:
    """A network's search as a player, batched over every game where it is to move.

    It plays greedily (the most visited action, no root noise); with `sample_moves` > 0 its first
    that many moves of each game are drawn from the search policy instead, with each game's own
    generator, which gives varied games between deterministic agents (leagues).
    """

    def __init__(
        self,
        search: NetworkSearch,
        name: str = "agent",
        num_simulations: int | None = None,
        sample_moves: int = 0,
    ) -> None:
        """Play with `search`, optionally at another simulation budget."""
        self.search = search
        self.name = name
        self.num_simulations = num_simulations
        self.sample_moves = sample_moves
        self._rngs: list[np.random.Generator] = []
        self._moves = np.zeros(0, np.int64)
        self._search_rng = np.random.default_rng(0)

    def reset(self, num_games: int, seed: int) -> None:
        """Give each game its own generator for sampled moves."""
        self._rngs = [np.random.default_rng(game_seed(seed, i)) for i in range(num_games)]
        self._moves = np.zeros(num_games, np.int64)

    def select(self, game: BoardVectorGame, indices: np.ndarray) -> np.ndarray:
        """One batched search over the games `indices`."""
        result = self.search.run(
            game.observation()[indices],
            game.legal_mask()[indices],
            self._search_rng,
            temperature=0.0,
            add_noise=False,
            num_simulations=self.num_simulations,
        )
        actions = result.action.copy()
        for k in np.flatnonzero(self._moves[indices] < self.sample_moves):
            policy = result.policy_target[k].astype(np.float64)
            actions[k] = self._rngs[indices[k]].choice(len(policy), p=policy / policy.sum())
        self._moves[indices] += 1
        return actions


class OpponentPlayer:
    """A fixed opponent (random, perfect, alphabeta:D, mcts:N) with one instance per game."""

    def __init__(self, spec: str, game: str) -> None:
        """Check the spec now, so that a bad one fails before any game is played."""
        make_opponent(spec, game, 0)
        self.spec = spec
        self.game = game
        self.name = spec
        self._opponents: list[Opponent] = []

    def reset(self, num_games: int, seed: int) -> None:
        """One freshly seeded opponent per game."""
        self._opponents = [
            make_opponent(self.spec, self.game, game_seed(seed, i)) for i in range(num_games)
        ]

    def select(self, game: BoardVectorGame, indices: np.ndarray) -> np.ndarray:
        """Each game's opponent picks from its history."""
        legal = game.legal_mask()
        return np.array(
            [self._opponents[i].select(game.history(int(i)), legal[i]) for i in indices],
            dtype=np.int64,
        )


def play_games(game: str, first: Player, second: Player, num_games: int, seed: int) -> np.ndarray:
    """Play `num_games` games of `game`, `first` moving first; outcomes [N] from first's view."""
    board = games.make(game, num_envs=num_games, seed=seed)
    if not isinstance(board, BoardVectorGame) or board.num_players != 2:
        raise ValueError(f"{game} is not a two-player board game")
    first.reset(num_games, game_seed(seed, 0))
    second.reset(num_games, game_seed(seed, 1))
    outcome = np.zeros(num_games, np.float32)
    while not board.is_over().all():
        to_play, live = board.to_play(), board.legal_mask().any(1)
        actions = np.zeros(num_games, np.int64)
        for seat, player in enumerate((first, second)):
            indices = np.flatnonzero(live & (to_play == seat))
            if indices.size:
                actions[indices] = player.select(board, indices)
        reward, done = board.step(actions)
        # The reward belongs to the mover; turn it to the first player's view.
        outcome[done] = np.where(to_play == 0, reward, -reward)[done]
    return outcome


@dataclass
class MatchResult:
    """Wins, draws and losses of the agent in one seat."""

    wins: int
    draws: int
    losses: int

    @classmethod
    def from_outcomes(cls, outcomes: np.ndarray) -> MatchResult:
        """Count outcomes [N] (+1 win, 0 draw, -1 loss) from the agent's view."""
        return cls(int((outcomes > 0).sum()), int((outcomes == 0).sum()), int((outcomes < 0).sum()))

    @property
    def games(self) -> int:
        """Number of games played."""
        return self.wins + self.draws + self.losses

    @property
    def score(self) -> float:
        """Mean score with a draw as one half."""
        return (self.wins + 0.5 * self.draws) / max(self.games, 1)

    def interval(self, outcome: str) -> tuple[float, float]:
        """The 95% Wilson interval of the rate of 'wins', 'draws' or 'losses'."""
        return wilson_interval(getattr(self, outcome), self.games)


@dataclass
class SeatResults:
    """An agent's results against one opponent, moving first and moving second."""

    agent: str
    opponent: str
    first: MatchResult
    second: MatchResult

    @property
    def score(self) -> float:
        """Mean score over both seats, a draw as one half."""
        return (self.first.score + self.second.score) / 2

    def as_dict(self) -> dict[str, float]:
        """Flat counts per seat, the score and the 95% Wilson intervals of each rate."""
        out: dict[str, Any] = {"agent": self.agent, "opponent": self.opponent}
        for label, r in (("first", self.first), ("second", self.second)):
            for outcome in ("wins", "draws", "losses"):
                lo, hi = r.interval(outcome)
                out[f"{label}_{outcome}"] = getattr(r, outcome)
                out[f"{label}_{outcome}_ci95"] = [round(lo, 4), round(hi, 4)]
        out["score"] = self.score
        return out

    def table(self) -> str:
        """A text table: wins, draws, losses per seat with 95% Wilson intervals of each rate."""
        head = f"{self.agent} vs {self.opponent}"
        rows = [head, f"{'seat':<7}{'games':>6}  {'wins':<20}{'draws':<20}{'losses':<20}"]
        for label, r in (("first", self.first), ("second", self.second), ("both", None)):
            if r is None:
                r = MatchResult(
                    self.first.wins + self.second.wins,
                    self.first.draws + self.second.draws,
                    self.first.losses + self.second.losses,
                )
            cells = []
            for outcome in ("wins", "draws", "losses"):
                lo, hi = r.interval(outcome)
                cells.append(f"{getattr(r, outcome):>4} [{lo:4.0%}, {hi:4.0%}]".ljust(20))
            rows.append(f"{label:<7}{r.games:>6}  {''.join(cells)}")
        rows.append(f"score (draw = 1/2): {self.score:.3f}; intervals are 95% Wilson")
        return "\n".join(rows)


def evaluate_seats(
    agent: Player, opponent: Player, game: str, games_per_seat: int, seed: int = 0
) -> SeatResults:
    """Play `games_per_seat` games with the agent first and as many with it second."""
    as_first = play_games(game, agent, opponent, games_per_seat, game_seed(seed, 0))
    as_second = -play_games(game, opponent, agent, games_per_seat, game_seed(seed, 1))
    return SeatResults(
        agent.name,
        opponent.name,
        MatchResult.from_outcomes(as_first),
        MatchResult.from_outcomes(as_second),
    )


def evaluate_both_seats(
    search: NetworkSearch,
    game: str,
    opponent: str,
    games_per_seat: int,
    seed: int = 0,
    num_simulations: int | None = None,
) -> dict[str, float]:
    """A network's search against an opponent spec in both seats: counts per seat and score."""
    result = evaluate_seats(
        SearchPlayer(search, num_simulations=num_simulations),
        OpponentPlayer(opponent, game),
        game,
        games_per_seat,
        seed,
    )
    return {
        f"{label}_{o}": getattr(r, o)
        for label, r in (("first", result.first), ("second", result.second))
        for o in ("wins", "draws", "losses")
    } | {"score": result.score}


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
    raw_policy: bool = False,
) -> np.ndarray:
    """Undiscounted returns [episodes] of greedy search (no noise) in a single-agent game.

    The B games of `game` run in lockstep; a game that finishes starts another episode while
    fewer than `episodes` have started, so every episode counted ran to its end (short ones are
    not over-represented). With `raw_policy` each move is the prediction network's most likely
    legal action at the root, without search: the gap to the searched score is what planning adds.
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
        observation = game.observation()[rows]
        if raw_policy:
            root, _ = search.root_inference(observation)
            actions[rows] = np.where(legal[rows], root.prior_logits, -np.inf).argmax(1)
        else:
            result = search.run(
                observation,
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


def evaluate_agent_episodes(
    agent: Any,
    episodes: int,
    seed: int = 0,
    num_simulations: int | None = None,
    raw_policy: bool = False,
) -> np.ndarray:
    """Returns [N] of an Agent's greedy episodes in its single-agent game, as evaluation is set up
    in its config (the paper's no-op starts for Atari); at most 32 episodes run in lockstep."""
    from muzero.environment import make_game

    game = make_game(agent.config, min(episodes, 32), seed=seed, evaluation=True)
    if game.num_players != 1:
        raise ValueError(f"{agent.game} has {game.num_players} players; use evaluate_seats")
    rng = np.random.default_rng(seed)
    return evaluate_episodes(agent.search, game, episodes, rng, num_simulations, raw_policy)
