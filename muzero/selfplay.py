"""Self-play: B games in lockstep, one batched search per move, finished games as GameRecords.

Per-game trajectories are written into preallocated [B, max_moves, ...] arrays by fancy
indexing, so a move costs no Python work per game; only finished games are sliced out.
"""

from __future__ import annotations

import time

import numpy as np

from games.base import VectorGame
from muzero.config import RunConfig
from muzero.inference import NetworkSearch
from muzero.replay.records import GameRecord


def acting_temperature(move: np.ndarray, training_step: int, config: RunConfig) -> np.ndarray:
    """Temperature per game [B] from its move number [B] (FIDELITY 3.13).

    With `selfplay.temperature_schedule` [(step, T), ...] the temperature follows the training
    step for every move (Atari); otherwise T = 1 for the first `temperature_moves` moves, then
    greedy (board games).
    """
    schedule = config.selfplay.temperature_schedule
    if schedule:
        t = 1.0
        for start, value in schedule:
            if training_step >= start:
                t = value
        return np.full(move.shape, t, dtype=np.float64)
    return np.where(move < config.selfplay.temperature_moves, 1.0, 0.0)


def explore(
    action: np.ndarray, legal: np.ndarray, probability: float, rng: np.random.Generator
) -> np.ndarray:
    """Replace each action [B] by a uniformly random legal one [B, A] with `probability`."""
    if probability <= 0:
        return action
    swap = (rng.random(action.shape) < probability) & legal.any(1)
    if not swap.any():
        return action
    # Uniform over the legal actions: the argmax of independent uniforms on them.
    random_action = np.where(legal[swap], rng.random(legal[swap].shape), -1.0).argmax(1)
    out = action.copy()
    out[swap] = random_action
    return out


class SelfPlayActor:
    """Plays B games at once with the search; `play_move` returns the games that just finished."""

    def __init__(
        self,
        game: VectorGame,
        search: NetworkSearch,
        config: RunConfig,
        rng: np.random.Generator,
        name: str = "actor0",
    ):
        self.game = game
        self.search = search
        self.config = config
        self.rng = rng
        self.name = name
        self.checkpoint_step = 0
        self.training_step = 0
        self.games_finished = 0
        self.moves_played = 0
        batch, moves = game.num_envs, game.max_moves
        if config.game.max_moves > 0:
            moves = min(moves, config.game.max_moves)
        self.max_moves = moves
        actions = game.num_actions
        self._obs = np.zeros((batch, moves, *game.observation_shape), game.observation_dtype)
        self._action = np.zeros((batch, moves), np.int64)
        self._reward = np.zeros((batch, moves), np.float32)
        self._to_play = np.zeros((batch, moves), np.int8)
        self._legal = np.zeros((batch, moves, actions), bool)
        self._value = np.zeros((batch, moves), np.float32)
        self._policy = np.zeros((batch, moves, actions), np.float32)
        self._move = np.zeros(batch, np.int64)
        self._seed = int(rng.integers(2**31))
        game.reset(seed=self._seed)

    def play_move(self) -> list[GameRecord]:
        """One search and one move in every game; returns the games that ended (or were cut)."""
        game, rows, t = self.game, np.arange(self.game.num_envs), self._move
        observation, legal = game.observation(), game.legal_mask()
        to_play = game.to_play()
        result = self.search.run(
            observation,
            legal,
            self.rng,
            temperature=acting_temperature(t, self.training_step, self.config),
            add_noise=self.config.selfplay.add_noise,
        )
        action = explore(
            result.action, legal, self.config.selfplay.random_move_probability, self.rng
        )
        reward, done = game.step(action)
        self._obs[rows, t] = observation
        self._action[rows, t] = action
        self._reward[rows, t] = reward
        self._to_play[rows, t] = to_play
        self._legal[rows, t] = legal
        self._value[rows, t] = result.root_value
        self._policy[rows, t] = result.policy_target
        self._move += 1
        self.moves_played += len(rows)
        cut = ~done & (self._move >= self.max_moves)
        finished = np.flatnonzero(done | cut)
        records = [self._record(int(b), terminated=bool(done[b])) for b in finished]
        if len(finished):
            reset = np.zeros(len(rows), bool)
            reset[finished] = True
            game.reset(mask=reset)
            self._move[finished] = 0
        return records

    def _record(self, b: int, terminated: bool) -> GameRecord:
        n = int(self._move[b])
        self.games_finished += 1
        return GameRecord(
            observations=self._obs[b, :n].copy(),
            actions=self._action[b, :n].copy(),
            rewards=self._reward[b, :n].copy(),
            to_play=self._to_play[b, :n].copy(),
            legal_masks=self._legal[b, :n].copy(),
            root_values=self._value[b, :n].copy(),
            policy_targets=self._policy[b, :n].copy(),
            game_id=f"{self.name}-{self._seed}-{self.games_finished}",
            game=self.game.name,
            seed=self._seed,
            checkpoint_step=self.checkpoint_step,
            terminated=terminated,
            created=time.time(),
        )

    def play_games(self, num_games: int) -> list[GameRecord]:
        """Play moves until at least `num_games` games have finished; return them all."""
        records: list[GameRecord] = []
        while len(records) < num_games:
            records += self.play_move()
        return records
