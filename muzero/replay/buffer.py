"""In-memory replay buffer: whole games as flat numpy arrays, K-step windows, priorities.

Positions of all games live in one set of flat arrays (position i belongs to game `game_of[i]`
at step `step_of[i]`). The oldest games are evicted once more than `capacity` positions are held.
Value targets are computed once when a game is added (they only depend on the stored rewards and
search values), so sampling is pure gathering.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from muzero.config import ReplayConfig
from muzero.replay.records import GameRecord
from muzero.replay.targets import n_step_values, ply_discount


@dataclass
class Batch:
    """A training batch of B windows of K unroll steps."""

    observation: np.ndarray  # [B, *obs_shape] observation at the sampled position t
    actions: np.ndarray  # [B, K] int64 actions a_{t+1..t+K} (random past the end)
    target_value: np.ndarray  # [B, K+1] float32 z_{t+k}
    target_reward: np.ndarray  # [B, K+1] float32 u_{t+k} (index 0 unused: no reward loss at k=0)
    target_policy: np.ndarray  # [B, K+1, A] float32
    value_mask: np.ndarray  # [B, K+1] float32: 0 past the cut of a truncated game
    policy_mask: np.ndarray  # [B, K+1] float32: 0 at absorbing states past the end
    weight: np.ndarray  # [B] float32 importance-sampling weights (1 when uniform)
    index: np.ndarray  # [B] int64 flat position indices, for priority updates


class _Growable:
    """A numpy array with amortised appends and removal from the front.

    Removal only advances `start`; the live part is moved down once the dead prefix outgrows it,
    so evicting a game costs O(1) amortised instead of a copy of the whole buffer.
    """

    def __init__(self, tail_shape: tuple[int, ...], dtype: np.dtype):
        self.data = np.zeros((1024, *tail_shape), dtype=dtype)
        self.start = 0
        self.end = 0

    @property
    def size(self) -> int:
        return self.end - self.start

    def extend(self, values: np.ndarray) -> None:
        n = len(values)
        if self.end + n > len(self.data):
            live = self.data[self.start : self.end]
            capacity = (
                len(self.data) if self.size + n <= len(self.data) // 2 else 2 * len(self.data)
            )
            grown = np.zeros((max(capacity, self.size + n), *self.data.shape[1:]), self.data.dtype)
            grown[: self.size] = live
            self.data, self.start, self.end = grown, 0, self.size
        self.data[self.end : self.end + n] = values
        self.end += n

    def drop_front(self, n: int) -> None:
        self.start += n

    @property
    def view(self) -> np.ndarray:
        return self.data[self.start : self.end]


class ReplayBuffer:
    """Holds the most recent games up to `capacity` positions and samples K-step windows."""

    def __init__(
        self,
        config: ReplayConfig,
        observation_shape: tuple[int, ...],
        observation_dtype: np.dtype,
        num_actions: int,
        discount: float,
        two_player: bool,
        symmetries: list[tuple[np.ndarray, np.ndarray]] | None = None,
    ):
        self.config = config
        # Gather indices per symmetry: where each new cell / action comes from.
        self._symmetries = [
            (np.argsort(cell_map), np.asarray(action_map), np.argsort(action_map))
            for cell_map, action_map in (symmetries or [])
        ] if config.augment_symmetries else []  # fmt: skip
        self.num_actions = num_actions
        self.discount = ply_discount(discount, two_player)
        self._obs = _Growable(tuple(observation_shape), np.dtype(observation_dtype))
        self._action = _Growable((), np.int64)
        self._reward = _Growable((), np.float32)
        self._value = _Growable((), np.float32)
        self._policy = _Growable((num_actions,), np.float32)
        self._priority = _Growable((), np.float64)
        self._steps_left = _Growable((), np.int64)  # T - t: positions left in the game from here
        self._terminated = _Growable((), np.bool_)
        self._game_lengths: list[int] = []
        self.games_added = 0
        self.positions_added = 0

    def __len__(self) -> int:
        return self._action.size

    @property
    def num_games(self) -> int:
        """Games currently held."""
        return len(self._game_lengths)

    def add(self, game: GameRecord) -> None:
        """Append one finished game and evict the oldest games beyond capacity."""
        length = len(game.actions)
        if length == 0:
            return
        z = n_step_values(
            game.rewards,
            game.root_values,
            self.config.td_steps,
            self.discount,
            terminated=bool(game.terminated),
        )
        self._obs.extend(game.observations)
        self._action.extend(np.asarray(game.actions, np.int64))
        self._reward.extend(np.asarray(game.rewards, np.float32))
        self._value.extend(z)
        self._policy.extend(np.asarray(game.policy_targets, np.float32))
        # Priority |nu - z| at insertion (App. G); a small floor keeps every position sampleable.
        self._priority.extend(np.abs(np.asarray(game.root_values, np.float64) - z) + 1e-6)
        self._steps_left.extend(length - np.arange(length))
        self._terminated.extend(np.full(length, bool(game.terminated)))
        self._game_lengths.append(length)
        self.games_added += 1
        self.positions_added += length
        self._evict()

    def _evict(self) -> None:
        drop = 0
        while len(self._game_lengths) > 1 and len(self) - drop > self.config.capacity:
            drop += self._game_lengths.pop(0)
        if drop:
            for array in (
                self._obs,
                self._action,
                self._reward,
                self._value,
                self._policy,
                self._priority,
                self._steps_left,
                self._terminated,
            ):
                array.drop_front(drop)

    def _sample_indices(
        self, batch_size: int, rng: np.random.Generator
    ) -> tuple[np.ndarray, np.ndarray]:
        n = len(self)
        if not self.config.prioritized:
            return rng.integers(0, n, size=batch_size), np.ones(batch_size, np.float32)
        p = self._priority.view**self.config.priority_alpha
        p = p / p.sum()
        index = rng.choice(n, size=batch_size, p=p)
        weight = (1.0 / (n * p[index])) ** self.config.priority_beta
        return index, (weight / weight.max()).astype(np.float32)

    def sample(self, batch_size: int, num_unroll_steps: int, rng: np.random.Generator) -> Batch:
        """Sample B positions and gather their K-step windows with absorbing states past the end."""
        if len(self) == 0:
            raise ValueError("cannot sample from an empty replay buffer")
        index, weight = self._sample_indices(batch_size, rng)
        k = np.arange(num_unroll_steps + 1)
        steps_left = self._steps_left.view[index][:, None]  # [B, 1]
        inside = k[None, :] < steps_left  # [B, K+1]: position t+k is a real state of the game
        last = len(self) - 1
        pos = np.minimum(index[:, None] + k[None, :], last)  # [B, K+1]
        terminated = self._terminated.view[index][:, None]

        value = np.where(inside, self._value.view[pos], 0.0).astype(np.float32)
        value_mask = (inside | terminated).astype(np.float32)
        policy = np.where(inside[..., None], self._policy.view[pos], 0.0).astype(np.float32)
        # u_{t+k} = rewards[t+k-1]: real while t+k-1 is inside the game (k >= 1).
        prev = np.clip(index[:, None] + k[None, :] - 1, 0, last)
        reward_inside = (k[None, :] >= 1) & (k[None, :] - 1 < steps_left)
        reward = np.where(reward_inside, self._reward.view[prev], 0.0).astype(np.float32)
        # Actions a_{t+1..t+K}: the recorded ones inside the game, uniform random past its end.
        action_inside = inside[:, :-1]
        random_actions = rng.integers(0, self.num_actions, size=action_inside.shape)
        actions = np.where(action_inside, self._action.view[pos[:, :-1]], random_actions)
        observation = self._obs.view[index]
        if self._symmetries:
            observation, actions, policy = self._augment(observation, actions, policy, rng)
        return Batch(
            observation=observation,
            actions=actions.astype(np.int64),
            target_value=value,
            target_reward=reward,
            target_policy=policy,
            value_mask=value_mask,
            policy_mask=inside.astype(np.float32),
            weight=weight,
            index=index.astype(np.int64),
        )

    def _augment(
        self,
        observation: np.ndarray,
        actions: np.ndarray,
        policy: np.ndarray,
        rng: np.random.Generator,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Apply one random symmetry per sample to observations [B, C, H, W], actions [B, K] and
        policies [B, K+1, A]."""
        batch = observation.shape[0]
        flat = observation.reshape(batch, observation.shape[1], -1)
        out_obs, out_actions, out_policy = flat.copy(), actions.copy(), policy.copy()
        which = rng.integers(len(self._symmetries), size=batch)
        for g, (cell_source, action_map, action_source) in enumerate(self._symmetries):
            rows = np.flatnonzero(which == g)
            out_obs[rows] = flat[rows][:, :, cell_source]
            out_actions[rows] = action_map[actions[rows]]
            out_policy[rows] = policy[rows][:, :, action_source]
        return out_obs.reshape(observation.shape), out_actions, out_policy

    def update_priorities(self, index: np.ndarray, priority: np.ndarray) -> None:
        """Replace the priorities of positions `index` [B] (e.g. with |v_pred - z| after a step)."""
        self._priority.view[index] = np.abs(priority) + 1e-6
