"""In-memory replay buffer: whole games as flat numpy arrays, K-step windows, priorities.

Positions of all records (games, or sequences cut from episodes) live in one set of flat arrays,
and each record's place in them in a few per-record arrays. The oldest records are evicted once
more than `capacity` frames, or `capacity` records (`replay.capacity_unit`), are held. Sampling
draws positions uniformly, by priority, or a record and then a position in it
(`replay.sampling`), all as array operations over the whole batch.
Value targets are computed once when a game is added (they only depend on the stored rewards and
values), so sampling is pure gathering; with `replay.value_bootstrap = "target"` the buffer also
hands out each window's reward sum and bootstrap observation, and the learner closes the window
with its target network's value (FIDELITY 5.2). One frame is held per step; with
`stack_frames` S > 1 the network's input (S frames and S action planes) is assembled at sample
time by `muzero.networks.stacking`, exactly as the actor assembles it when acting. Records cut from
unfinished episodes hold context and lookahead steps that are never sampled themselves.
With `replay.reanalyse_fraction` f > 0 each sample is chosen for reanalyse with probability f, and
the buffer hands out the observations and legal actions of its K + 1 unroll positions (under
`value_bootstrap = "reanalyse"` also the legal actions of its bootstrap positions) for the
learner's fresh search (FIDELITY 5.1). Under `replay.td_steps_schedule = "age"` each sample's
n-step horizon shrinks with its age (EfficientZero's off-policy correction, FIDELITY E3), and
its windows are summed at sample time instead of read from the stored ones.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from muzero.config import ReplayConfig
from muzero.networks.stacking import stack_from_flat
from muzero.replay.records import GameRecord
from muzero.replay.targets import n_step_windows, ply_discount


@dataclass
class Batch:
    """A training batch of B windows of K unroll steps."""

    observation: np.ndarray  # [B, *obs_shape] observation at the sampled position t
    actions: np.ndarray  # [B, K] int64 actions a_{t+1..t+K} (random past the end)
    target_value: np.ndarray  # [B, K+1] float32 z_{t+k}
    target_reward: np.ndarray  # [B, K+1] float32 u_{t+k} (index 0 unused: no reward loss at k=0)
    target_policy: np.ndarray  # [B, K+1, A] float32
    # [B, K+1] float32: 0 past the cut of a truncated game, and past the first absorbing state
    # of a terminated one unless replay.absorbing_targets = "all"
    value_mask: np.ndarray
    policy_mask: np.ndarray  # [B, K+1] float32: 0 at absorbing states past the end
    weight: np.ndarray  # [B] float32 importance-sampling weights (1 when uniform)
    index: np.ndarray  # [B] int64 flat position indices, for priority updates
    # [B, K+1] float32: 0 where u_{t+k} lies past the cut of a truncated record (unknown, not 0)
    reward_mask: np.ndarray | None = None
    # [B, K+1] float32: 1 at the first absorbing state of a terminated game (the step into t+k
    # ended it), else 0; the termination head's target, on the steps where policy_mask or it is 1
    terminal: np.ndarray | None = None
    # [B, K, *obs_shape] observations at t+1..t+K, for the consistency loss (else None); real
    # where policy_mask[:, 1:] is 1
    next_observation: np.ndarray | None = None
    # For a learner that bootstraps itself (else None): z_{t+k} = value_reward_sum
    # + bootstrap_discount * v(bootstrap_observation), with bootstrap_discount 0 where the window
    # reaches the end of a terminated game or lies past it.
    value_reward_sum: np.ndarray | None = None  # [B, K+1] float32
    bootstrap_discount: np.ndarray | None = None  # [B, K+1] float32
    bootstrap_observation: np.ndarray | None = None  # [B, K+1, *obs_shape]
    # For reanalyse (else None): the N samples chosen for a fresh search, their observations and
    # legal actions at t..t+K (real where policy_mask is 1), and under value_bootstrap =
    # "reanalyse" the legal actions at their bootstrap positions, whose search values close z.
    reanalyse_index: np.ndarray | None = None  # [N] int64 rows of the batch
    reanalyse_observation: np.ndarray | None = None  # [N, K+1, *obs_shape]
    reanalyse_legal: np.ndarray | None = None  # [N, K+1, A] bool
    reanalyse_bootstrap_legal: np.ndarray | None = None  # [N, K+1, A] bool


def priority_beta(step: int, config: ReplayConfig) -> float:
    """The importance-sampling exponent at training step `step`: priority_beta, annealed
    linearly to priority_beta_final over priority_beta_anneal_steps, then held."""
    if config.priority_beta_anneal_steps == 0:
        return config.priority_beta
    frac = min(step / config.priority_beta_anneal_steps, 1.0)
    return config.priority_beta + frac * (config.priority_beta_final - config.priority_beta)


def effective_sample_fraction(weight: np.ndarray) -> float:
    """Kish's effective sample size of importance weights `weight` [B], over B: 1 when all
    weights are equal, 1/B when one sample carries the batch."""
    w = np.asarray(weight, np.float64)
    return float(w.sum() ** 2 / (w.size * np.square(w).sum()))


class _Growable:
    """A numpy array with amortised appends and removal from the front.

    Removal only advances `start`. When an append does not fit, the live part is moved down in
    place if that frees enough room, else the array grows, but never past `limit` rows more than
    it must: once the buffer is full the same array is reused, so resident memory stays flat
    (about `limit` rows; `scripts/bench_replay_memory.py` measures it).
    """

    def __init__(self, tail_shape: tuple[int, ...], dtype: np.dtype, limit: int = 0):
        self.data = np.zeros((1024, *tail_shape), dtype=dtype)
        self.start = 0
        self.end = 0
        self.limit = limit  # rows the array may grow to (0: no limit)

    @property
    def size(self) -> int:
        return self.end - self.start

    def _compact(self) -> None:
        # Forward copy in pieces no longer than the dead prefix: pieces never overlap, so numpy
        # needs no temporary copy of the whole live part.
        step = max(self.start, 1)
        for i in range(0, self.size, step):
            j = min(i + step, self.size)
            self.data[i:j] = self.data[self.start + i : self.start + j]
        self.start, self.end = 0, self.size

    def extend(self, values: np.ndarray) -> None:
        n = len(values)
        if self.end + n > len(self.data):
            room = len(self.data) - (self.size + n)
            if room >= len(self.data) // 8 or (
                self.limit and len(self.data) >= self.limit and room >= 0
            ):
                self._compact()
            else:
                capacity = max(2 * len(self.data), self.size + n)
                if self.limit:
                    capacity = min(capacity, max(self.limit, self.size + n))
                grown = np.zeros((capacity, *self.data.shape[1:]), self.data.dtype)
                grown[: self.size] = self.data[self.start : self.end]
                self.data, self.start, self.end = grown, 0, self.size
        self.data[self.end : self.end + n] = values
        self.end += n

    def drop_front(self, n: int) -> None:
        self.start += n

    @property
    def view(self) -> np.ndarray:
        return self.data[self.start : self.end]


class ReplayBuffer:
    """Holds the most recent records up to `capacity` (frames or records) and samples K-step
    windows."""

    def __init__(
        self,
        config: ReplayConfig,
        observation_shape: tuple[int, ...],
        observation_dtype: np.dtype,
        num_actions: int,
        discount: float,
        two_player: bool,
        symmetries: list[tuple[np.ndarray, np.ndarray]] | None = None,
        stack_frames: int = 1,
    ):
        if config.td_steps_schedule == "age" and config.td_steps < 1:
            raise ValueError("replay.td_steps_schedule = 'age' needs replay.td_steps >= 1")
        self.config = config
        self.stack_frames = stack_frames
        # Gather indices per symmetry: where each new cell / action comes from.
        self._symmetries = [
            (np.argsort(cell_map), np.asarray(action_map), np.argsort(action_map))
            for cell_map, action_map in (symmetries or [])
        ] if config.augment_symmetries else []  # fmt: skip
        self.num_actions = num_actions
        self.discount = ply_discount(discount, two_player)
        # Frames dominate memory: cap their array at capacity plus a quarter (and one long
        # sequence), so in-place compaction runs about every capacity/4 frames added. Counted
        # in records the frames held vary with the records' lengths, so the array grows freely.
        limit = 0
        if config.capacity_unit == "frames":
            limit = config.capacity + config.capacity // 4 + 1024
        self._obs = _Growable(tuple(observation_shape), np.dtype(observation_dtype), limit)
        self._action = _Growable((), np.int64)
        self._reward = _Growable((), np.float32)
        self._value = _Growable((), np.float32)
        # Each position's n-step window without its bootstrap (targets.n_step_windows).
        self._reward_sum = _Growable((), np.float32)
        self._bootstrap_offset = _Growable((), np.int64)  # j - t: where the window closes
        self._bootstrap_discount = _Growable((), np.float32)
        # For windows summed at sample time (`window_at`): nu, the value that closes a window
        # at each position, and whether its move was random exploration (a window stops there).
        self._nu = _Growable((), np.float32)
        self._explored = _Growable((), np.bool_)
        self._policy = _Growable((num_actions,), np.float32)
        self._legal = _Growable((num_actions,), np.bool_)  # the roots of a reanalyse search
        self._priority = _Growable((), np.float64)
        self._steps_left = _Growable((), np.int64)  # T - t: positions left in the game from here
        self._terminated = _Growable((), np.bool_)
        self._offset = _Growable((), np.int64)  # t: the step within its record
        self._sampleable = _Growable((), np.bool_)  # False on context and lookahead steps
        # Per record, in arrival order: its frames, and the flat index (counted from the first
        # position ever added) and number of its sampleable positions.
        self._record_length = _Growable((), np.int64)
        self._record_first = _Growable((), np.int64)
        self._record_sampleable = _Growable((), np.int64)
        self._evicted = 0  # positions evicted so far: flat index = counted index - evicted
        self._num_sampleable = 0
        self.games_added = 0
        self.positions_added = 0

    def __len__(self) -> int:
        return self._action.size

    @property
    def num_games(self) -> int:
        """Records (games, or sequences cut from episodes) currently held."""
        return self._record_length.size

    @property
    def sampleable_positions(self) -> int:
        """Positions held that can be sampled: all but the records' context and lookahead."""
        return self._num_sampleable

    def add(self, game: GameRecord) -> None:
        """Append one record (a finished game, or a sequence cut from an episode) and evict the
        oldest records beyond capacity."""
        length = len(game.actions)
        if length == 0:
            return
        windows = n_step_windows(
            game.rewards,
            self.config.td_steps,
            self.discount,
            terminated=bool(game.terminated),
            explored=game.explored,
        )
        # "target" closes windows in the learner; the stored z (search values) seeds priorities.
        nu = game.root_values
        if self.config.value_bootstrap == "network" and game.network_values is not None:
            nu = game.network_values
        z = windows.close(nu)
        sampleable = np.zeros(length, bool)
        sampleable[game.context : length - game.lookahead] = True
        if not sampleable.any():
            return
        self._obs.extend(game.observations)
        self._action.extend(np.asarray(game.actions, np.int64))
        self._reward.extend(np.asarray(game.rewards, np.float32))
        self._value.extend(z)
        self._reward_sum.extend(windows.reward_sum.astype(np.float32))
        self._bootstrap_offset.extend(windows.bootstrap_index - np.arange(length))
        self._bootstrap_discount.extend(windows.bootstrap_discount.astype(np.float32))
        self._nu.extend(np.asarray(nu, np.float32))
        explored = np.zeros(length, bool) if game.explored is None else game.explored
        self._explored.extend(np.asarray(explored, np.bool_))
        self._policy.extend(np.asarray(game.policy_targets, np.float32))
        self._legal.extend(np.asarray(game.legal_masks, np.bool_))
        # Priority |nu - z| at insertion (App. G); a small floor keeps every position sampleable.
        priority = np.abs(np.asarray(game.root_values, np.float64) - z) + 1e-6
        self._priority.extend(np.where(sampleable, priority, 0.0))
        self._steps_left.extend(length - np.arange(length))
        self._terminated.extend(np.full(length, bool(game.terminated)))
        self._offset.extend(np.arange(length))
        self._sampleable.extend(sampleable)
        count = length - game.context - game.lookahead
        self._record_length.extend(np.array([length]))
        self._record_first.extend(np.array([self.positions_added + game.context]))
        self._record_sampleable.extend(np.array([count]))
        self._num_sampleable += count
        self.games_added += 1
        self.positions_added += length
        self._evict()

    def _evict(self) -> None:
        lengths = self._record_length.view
        capacity = self.config.capacity
        if self.config.capacity_unit == "records":
            records = max(len(lengths) - capacity, 0)
        else:
            # The fewest oldest records whose removal brings the frames within capacity; the
            # newest record always stays. Every record has a frame, so at most `excess` go.
            excess = len(self) - capacity
            records = 0
            if excess > 0:
                head = np.cumsum(lengths[: min(excess, len(lengths) - 1)])
                records = min(int(np.searchsorted(head, excess)) + 1, len(head))
        if records:
            drop = int(lengths[:records].sum())
            self._num_sampleable -= int(self._record_sampleable.view[:records].sum())
            self._evicted += drop
            for record_array in (
                self._record_length, self._record_first, self._record_sampleable,
            ):  # fmt: skip
                record_array.drop_front(records)
            for array in (
                self._obs,
                self._action,
                self._reward,
                self._value,
                self._reward_sum,
                self._bootstrap_offset,
                self._bootstrap_discount,
                self._nu,
                self._explored,
                self._policy,
                self._legal,
                self._priority,
                self._steps_left,
                self._terminated,
                self._offset,
                self._sampleable,
            ):
                array.drop_front(drop)

    def _sample_indices(
        self, batch_size: int, rng: np.random.Generator, beta: float
    ) -> tuple[np.ndarray, np.ndarray]:
        n = len(self)
        if not self.config.prioritized and self.config.sampling == "game":
            # A record uniformly, then one of its sampleable positions uniformly.
            record = rng.integers(0, self.num_games, size=batch_size)
            start = self._record_first.view[record] - self._evicted
            index = start + rng.integers(0, self._record_sampleable.view[record])
            return index, np.ones(batch_size, np.float32)
        if not self.config.prioritized:
            # Uniform over sampleable positions: redraw the few that land on context/lookahead.
            index = rng.integers(0, n, size=batch_size)
            sampleable = self._sampleable.view
            bad = np.flatnonzero(~sampleable[index])
            while bad.size:
                index[bad] = rng.integers(0, n, size=bad.size)
                bad = bad[~sampleable[index[bad]]]
            return index, np.ones(batch_size, np.float32)
        # Context and lookahead steps hold priority 0, which 0 ** 0 = 1 would make sampleable.
        p = np.where(self._sampleable.view, self._priority.view**self.config.priority_alpha, 0.0)
        p = p / p.sum()
        index = rng.choice(n, size=batch_size, p=p)
        # N counts sampleable positions: P(i) = 0 on the others.
        weight = (1.0 / (self._num_sampleable * p[index])) ** beta
        return index, (weight / weight.max()).astype(np.float32)

    def td_horizon(self, index: np.ndarray) -> np.ndarray:
        """The n-step horizon [B] int64 of the samples at flat positions `index` [B]:
        `td_steps`, or under `td_steps_schedule = "age"` EfficientZero's
        clip(td_steps - age // age_tau, 1, td_steps), age = the positions added since the
        sample's own (1 for the newest), so that old data leans on fresh values sooner."""
        n = self.config.td_steps
        if self.config.td_steps_schedule == "fixed":
            return np.full(len(index), n, np.int64)
        age = self.positions_added - (np.asarray(index, np.int64) + self._evicted)
        return np.clip(n - age // self.config.age_tau, 1, n).astype(np.int64)

    def window_at(
        self, pos: np.ndarray, horizon: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The n-step windows of flat positions `pos` [B, J] with horizons `horizon` [B], by
        the rules of `targets.n_step_windows`: (reward sum [B, J] float64, offset [B, J] int64
        of the step whose value closes the window, bootstrap discount [B, J] float64, 0 where
        the window reaches the end of a terminated game). Gathers `max(horizon)` rewards each."""
        n = int(horizon.max())
        i = np.arange(n)
        steps_left = self._steps_left.view[pos]  # T - p
        # A cut record's window stops at its last stored step at the latest, whose nu closes it.
        reach = np.where(self._terminated.view[pos], steps_left, steps_left - 1)
        steps = np.minimum(horizon[:, None], reach)
        ahead = np.minimum(pos[..., None] + i, len(self) - 1)  # [B, J, n]
        explored = self._explored.view[ahead] & (i < steps[..., None])
        steps = np.where(explored.any(-1), explored.argmax(-1), steps)
        rewards = np.where(i < steps[..., None], self._reward.view[ahead], 0.0)
        reward_sum = (rewards * self.discount ** i.astype(np.float64)).sum(-1)
        bootstrap = steps < steps_left
        discount = np.where(bootstrap, self.discount ** steps.astype(np.float64), 0.0)
        return reward_sum, np.where(bootstrap, steps, steps_left - 1), discount

    def _observations(self, pos: np.ndarray) -> np.ndarray:
        """Network inputs [N, *obs_shape] at flat positions `pos` [N] (stacked when S > 1)."""
        if self.stack_frames > 1:
            return stack_from_flat(
                self._obs.view, self._action.view, pos, self._offset.view[pos], self.stack_frames
            )
        return self._obs.view[pos]

    def sample(
        self,
        batch_size: int,
        num_unroll_steps: int,
        rng: np.random.Generator,
        next_observations: bool = False,
        bootstrap_observations: bool = False,
        step: int = 0,
        reanalyse_fraction: float = 0.0,
    ) -> Batch:
        """Sample B positions and gather their K-step windows with absorbing states past the end;
        `next_observations` also gathers the observations at t+1..t+K, `bootstrap_observations`
        the observations that close each value target's window (with their reward sums). `step`
        (the learner's) sets the importance-sampling exponent when beta is annealed. Each sample
        is chosen for reanalyse with probability `reanalyse_fraction`; the chosen ones come with
        the observations and legal actions of their unroll (and bootstrap) positions."""
        if len(self) == 0:
            raise ValueError("cannot sample from an empty replay buffer")
        index, weight = self._sample_indices(batch_size, rng, priority_beta(step, self.config))
        k = np.arange(num_unroll_steps + 1)
        steps_left = self._steps_left.view[index][:, None]  # [B, 1]
        inside = k[None, :] < steps_left  # [B, K+1]: position t+k is a real state of the game
        last = len(self) - 1
        pos = np.minimum(index[:, None] + k[None, :], last)  # [B, K+1]
        terminated = self._terminated.view[index][:, None]
        terminal = terminated & (k[None, :] == steps_left)
        # Absorbing states past a terminated game's end that get value and reward losses.
        if self.config.absorbing_targets == "first":
            absorbing = terminal
        else:
            absorbing = terminated & ~inside

        if self.config.td_steps_schedule == "age":
            reward_sum, offset, discount = self.window_at(pos, self.td_horizon(index))
            z = reward_sum + discount * self._nu.view[np.minimum(pos + offset, last)]
        else:
            reward_sum, z = self._reward_sum.view[pos], self._value.view[pos]
            offset, discount = self._bootstrap_offset.view[pos], self._bootstrap_discount.view[pos]
        value = np.where(inside, z, 0.0).astype(np.float32)
        value_mask = (inside | absorbing).astype(np.float32)
        policy = np.where(inside[..., None], self._policy.view[pos], 0.0).astype(np.float32)
        # u_{t+k} = rewards[t+k-1]: real while t+k-1 is inside the game (k >= 1).
        prev = np.clip(index[:, None] + k[None, :] - 1, 0, last)
        reward_inside = (k[None, :] >= 1) & (k[None, :] - 1 < steps_left)
        reward = np.where(reward_inside, self._reward.view[prev], 0.0).astype(np.float32)
        # Actions a_{t+1..t+K}: the recorded ones inside the game, uniform random past its end.
        action_inside = inside[:, :-1]
        random_actions = rng.integers(0, self.num_actions, size=action_inside.shape)
        actions = np.where(action_inside, self._action.view[pos[:, :-1]], random_actions)
        observation = self._observations(index)
        next_observation = None
        if next_observations:
            flat = self._observations(pos[:, 1:].reshape(-1))  # past the end: masked by `inside`
            next_observation = flat.reshape(batch_size, num_unroll_steps, *flat.shape[1:])
        bootstrap = {}
        bootstrap_pos = None
        if bootstrap_observations:
            # No symmetry needed: a value does not depend on the board's orientation.
            bootstrap_pos = np.minimum(pos + offset, last)
            flat = self._observations(bootstrap_pos.reshape(-1))
            reward_sum = np.where(inside, reward_sum, 0.0)
            discount = np.where(inside, discount, 0.0)
            bootstrap = {
                "value_reward_sum": reward_sum.astype(np.float32),
                "bootstrap_discount": discount.astype(np.float32),
                "bootstrap_observation": flat.reshape(*pos.shape, *flat.shape[1:]),
            }
        reanalyse = {}
        if reanalyse_fraction > 0:  # no draw at 0: the batches stay those of a run without it
            chosen = np.flatnonzero(rng.random(batch_size) < reanalyse_fraction)
            flat = self._observations(pos[chosen].reshape(-1))
            reanalyse = {
                "reanalyse_index": chosen.astype(np.int64),
                "reanalyse_observation": flat.reshape(len(chosen), *pos.shape[1:], *flat.shape[1:]),
                "reanalyse_legal": self._legal.view[pos[chosen]],
            }
            if bootstrap_pos is not None and self.config.value_bootstrap == "reanalyse":
                reanalyse["reanalyse_bootstrap_legal"] = self._legal.view[bootstrap_pos[chosen]]
        if self._symmetries:
            rows = np.arange(batch_size)
            chosen = reanalyse.get("reanalyse_index", rows[:0])
            boards = [(observation, rows)]
            if next_observation is not None:
                boards.append((next_observation, rows))
            policies = [(policy, rows)]
            if reanalyse:
                boards.append((reanalyse["reanalyse_observation"], chosen))
                policies.append((reanalyse["reanalyse_legal"], chosen))
            boards, actions, policies = self._augment(boards, actions, policies, rng)
            observation, policy = boards[0], policies[0]
            if next_observation is not None:
                next_observation = boards[1]
            if reanalyse:
                reanalyse["reanalyse_observation"], reanalyse["reanalyse_legal"] = (
                    boards[-1],
                    policies[-1],
                )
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
            reward_mask=(reward_inside | absorbing).astype(np.float32),
            terminal=terminal.astype(np.float32),
            next_observation=next_observation,
            **bootstrap,
            **reanalyse,
        )

    def _augment(
        self,
        boards: list[tuple[np.ndarray, np.ndarray]],
        actions: np.ndarray,
        policies: list[tuple[np.ndarray, np.ndarray]],
        rng: np.random.Generator,
    ) -> tuple[list[np.ndarray], np.ndarray, list[np.ndarray]]:
        """Apply one random symmetry per sample to `boards` [n, ..., H, W] (observations, next
        observations), actions [B, K] and `policies` [n, ..., A] (policies, legal actions); each
        array comes with the batch rows [n] its entries belong to, so that all of a row's arrays
        move together."""
        which = rng.integers(len(self._symmetries), size=len(actions))
        out_boards, out_policies = [], []
        for board, rows in boards:
            # Cells are the last two axes; everything between the batch and the cells (planes,
            # and the K steps of next observations) moves with them.
            flat = board.reshape(len(board), -1, board.shape[-2] * board.shape[-1])
            out = flat.copy()
            for g, (cell_source, _, _) in enumerate(self._symmetries):
                picked = np.flatnonzero(which[rows] == g)
                out[picked] = flat[picked][:, :, cell_source]
            out_boards.append(out.reshape(board.shape))
        out_actions = actions.copy()
        for g, (_, action_map, _) in enumerate(self._symmetries):
            picked = np.flatnonzero(which == g)
            out_actions[picked] = action_map[actions[picked]]
        for policy, rows in policies:
            out = policy.copy()
            for g, (_, _, action_source) in enumerate(self._symmetries):
                picked = np.flatnonzero(which[rows] == g)
                out[picked] = policy[picked][..., action_source]
            out_policies.append(out)
        return out_boards, out_actions, out_policies

    def update_priorities(self, index: np.ndarray, priority: np.ndarray) -> None:
        """Replace the priorities of positions `index` [B] with `priority` [B] (the learner's
        |v0 - z| after a step) under `replay.priority_source = "learner"`; under "search" the
        priorities stay |nu - z| from insertion (FIDELITY 4.13)."""
        if self.config.priority_source == "learner":
            self._priority.view[index] = np.abs(priority) + 1e-6

    def resident_bytes(self) -> int:
        """Bytes of the arrays behind the buffer (allocated, not only the live part)."""
        arrays = (
            self._obs, self._action, self._reward, self._value, self._reward_sum,
            self._bootstrap_offset, self._bootstrap_discount, self._nu, self._explored,
            self._policy, self._legal,
            self._priority, self._steps_left, self._terminated, self._offset, self._sampleable,
            self._record_length, self._record_first, self._record_sampleable,
        )  # fmt: skip
        return sum(a.data.nbytes for a in arrays)
