"""Self-play: B games in lockstep, one batched search per move, finished games as GameRecords.

Per-game trajectories are written into preallocated [B, max_moves, ...] arrays by fancy
indexing, so a move costs no Python work per game; only finished games are sliced out.
"""

from __future__ import annotations

import time

import numpy as np

from games.base import VectorGame
from muzero.config import RunConfig
from muzero.networks.inference import NetworkSearch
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


def smooth_policy_target(policy: np.ndarray, legal: np.ndarray, weight: float) -> np.ndarray:
    """(1 - weight) * policy [B, A] + weight * uniform over the legal actions [B, A] bool."""
    if weight <= 0:
        return policy
    uniform = legal / np.maximum(legal.sum(1, keepdims=True), 1)
    return ((1.0 - weight) * policy + weight * uniform).astype(policy.dtype)


class SelfPlayActor:
    """Plays B games at once with the search; `play_move` returns the games that just finished.

    With `selfplay.sequence_length` L > 0, an unfinished episode is also sent every L steps
    (FIDELITY 4.12) as a record that is not terminated. Each such record carries `context`
    leading steps (the frame history that the stacks of its first positions need) and
    `lookahead` trailing steps (td_steps + K, so the n-step targets and unroll windows of its
    last positions are complete); the buffer samples only the positions in between, so every
    step of the episode is sampleable exactly once.
    """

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
        self.records_sent = 0
        self.moves_played = 0
        batch, moves = game.num_envs, game.max_moves
        if config.game.max_moves > 0:
            moves = min(moves, config.game.max_moves)
        self.max_moves = moves
        self.sequence_length = config.selfplay.sequence_length
        stack = config.game.stack_frames
        self.context = stack if stack > 1 else 0  # S frames and the action before the first
        self.lookahead = config.replay.td_steps + config.training.num_unroll_steps
        if self.sequence_length > 0:
            if config.replay.td_steps <= 0:
                raise ValueError(
                    "selfplay.sequence_length > 0 needs replay.td_steps > 0: a Monte Carlo "
                    "target needs the whole episode"
                )
            width = min(moves, self.context + self.sequence_length + self.lookahead)
        else:
            width = moves
        self.width = width
        frame_shape = getattr(game, "frame_shape", game.observation_shape)
        frame_dtype = getattr(game, "frame_dtype", game.observation_dtype)
        actions = game.num_actions
        self._obs = np.zeros((batch, width, *frame_shape), frame_dtype)
        self._action = np.zeros((batch, width), np.int64)
        self._reward = np.zeros((batch, width), np.float32)
        self._to_play = np.zeros((batch, width), np.int8)
        self._legal = np.zeros((batch, width, actions), bool)
        self._value = np.zeros((batch, width), np.float32)
        self._network_value = np.zeros((batch, width), np.float32)
        self._policy = np.zeros((batch, width, actions), np.float32)
        self._explored = np.zeros((batch, width), np.bool_)
        self._move = np.zeros(batch, np.int64)  # steps held in the window
        self._episode_step = np.zeros(batch, np.int64)  # steps since the episode started
        self._window_context = np.zeros(batch, np.int64)  # leading context steps in the window
        self._episode = np.zeros(batch, np.int64)  # episode number of each game, for ids
        self._seed = int(rng.integers(2**31))
        self.episode_returns: list[float] = []  # undiscounted returns of finished episodes
        self._return = np.zeros(batch, np.float64)
        game.reset(seed=self._seed)

    def play_move(self) -> list[GameRecord]:
        """One search and one move in every game; returns the records that are ready."""
        game, rows, t = self.game, np.arange(self.game.num_envs), self._move
        observation, legal = game.observation(), game.legal_mask()
        frame = game.frame()
        to_play = game.to_play()
        result = self.search.run(
            observation,
            legal,
            self.rng,
            temperature=acting_temperature(self._episode_step, self.training_step, self.config),
            add_noise=self.config.selfplay.add_noise,
        )
        action = explore(
            result.action, legal, self.config.selfplay.random_move_probability, self.rng
        )
        reward, done = game.step(action)
        self._obs[rows, t] = frame
        self._action[rows, t] = action
        self._reward[rows, t] = reward
        self._to_play[rows, t] = to_play
        self._legal[rows, t] = legal
        self._value[rows, t] = result.root_value
        self._network_value[rows, t] = result.network_value
        self._policy[rows, t] = smooth_policy_target(
            result.policy_target, legal, self.config.selfplay.policy_target_smoothing
        )
        self._explored[rows, t] = action != result.action
        self._return += reward
        self._move += 1
        self._episode_step += 1
        self.moves_played += len(rows)
        truncated = game.truncated()
        cut = ~done & (self._episode_step >= self.max_moves)
        finished = np.flatnonzero(done | cut)
        records = [
            self._record(int(b), terminated=bool(done[b] and not truncated[b]), lookahead=0)
            for b in finished
        ]
        for record, b in zip(records, finished, strict=True):
            record.episode_return = float(self._return[b])
        if self.sequence_length > 0:
            full = np.flatnonzero(~(done | cut) & (self._move >= self.width))
            for b in full:
                records.append(self._record(int(b), terminated=False, lookahead=self.lookahead))
                self._shift(int(b))
        if len(finished):
            self.games_finished += len(finished)
            self.episode_returns += self._return[finished].tolist()
            self._return[finished] = 0.0
            reset = np.zeros(len(rows), bool)
            reset[finished] = True
            game.reset(mask=reset)
            self._move[finished] = 0
            self._episode_step[finished] = 0
            self._window_context[finished] = 0
            self._episode[finished] += 1
        return records

    def _shift(self, b: int) -> None:
        """Keep the window's last context + lookahead steps as the start of the next record."""
        keep = min(self.context + self.lookahead, self.width)
        for array in (
            self._obs, self._action, self._reward, self._to_play, self._legal, self._value,
            self._network_value, self._policy, self._explored,
        ):  # fmt: skip
            array[b, :keep] = array[b, self.width - keep : self.width].copy()
        self._move[b] = keep
        self._window_context[b] = keep - self.lookahead

    def _record(self, b: int, terminated: bool, lookahead: int) -> GameRecord:
        n = int(self._move[b])
        self.records_sent += 1
        return GameRecord(
            observations=self._obs[b, :n].copy(),
            actions=self._action[b, :n].copy(),
            rewards=self._reward[b, :n].copy(),
            to_play=self._to_play[b, :n].copy(),
            legal_masks=self._legal[b, :n].copy(),
            root_values=self._value[b, :n].copy(),
            policy_targets=self._policy[b, :n].copy(),
            game_id=f"{self.name}-{self._seed}-{self.records_sent}",
            game=self.game.name,
            seed=self._seed,
            checkpoint_step=self.checkpoint_step,
            terminated=terminated,
            created=time.time(),
            context=int(self._window_context[b]),
            lookahead=lookahead,
            episode_start=int(self._episode_step[b]) - n,
            explored=self._explored[b, :n].copy() if self._explored[b, :n].any() else None,
            network_values=self._network_value[b, :n].copy(),
        )

    def play_games(self, num_games: int) -> list[GameRecord]:
        """Play moves until at least `num_games` records are ready; return them all."""
        records: list[GameRecord] = []
        while len(records) < num_games:
            records += self.play_move()
        return records
