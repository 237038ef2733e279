"""The vectorised game interface shared by every game adapter.

Conventions that every `VectorGame` follows:

- All arrays are over the B games (`num_envs`) stepped in lockstep.
- `observation()` is channels-first and seen from the side to move.
- `step(actions)` returns the reward of the player who just moved and `done`, which is True only
  on the step that ended a game. A finished game is frozen until `reset(mask)` restarts it: its
  action is not read, its reward is 0, its `done` is False and its legal mask is all False, so a
  caller may keep stepping all B games while some wait.
- An illegal action for a live game raises `ValueError` before any game changes (pettingzoo would
  end the game with -1 for the mover instead).
- After the final move, `to_play` and `observation()` pass to the next player, as in pettingzoo.
- `action_planes()` returns [A, P, H, W] float32, each action drawn at the board's resolution
  for a residual dynamics (FIDELITY 1.7), or None: the network then tiles one-hot planes.
- `frame()` is what the replay store keeps per step: the observation itself, except behind a
  frame stack, where it is the newest frame alone.
- `get_state()` / `set_state(state)` copy and restore the B games' whole positions as one
  [B, *state_shape] integer array, and `state_from_observation(observation)` rebuilds positions
  from observations, so that a search can play moves with the game's own rules (the rules
  model, `muzero.networks.rules`). Games without that ability raise `NoRulesModel`.

`GameDefaults` gives an adapter the methods it has nothing to add to.
"""

from __future__ import annotations

import difflib
from collections.abc import Callable, Iterable
from typing import Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class VectorGame(Protocol):
    """B independent copies of a game stepped in lockstep; all arrays are over the B games."""

    name: str
    num_envs: int
    num_actions: int
    num_players: int
    observation_shape: tuple[int, ...]
    observation_dtype: np.dtype
    max_moves: int

    def reset(self, mask: np.ndarray | None = None, seed: int | None = None) -> None:
        """Reset all games, or those where `mask` [B] is True."""
        ...

    def observation(self) -> np.ndarray:
        """Return [B, *observation_shape] observations from the side to move."""
        ...

    def legal_mask(self) -> np.ndarray:
        """Return the [B, A] bool mask of legal actions (all False for finished games)."""
        ...

    def to_play(self) -> np.ndarray:
        """Return the [B] int8 index of the player to move."""
        ...

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Play `actions` [B]; return (reward of the mover [B] float32, done [B] bool)."""
        ...

    def render(self, index: int) -> str:
        """Return a human-readable board of game `index`."""
        ...

    # One frame per stored step: equal to the observation's shape and dtype unless stacked.
    frame_shape: tuple[int, ...]
    frame_dtype: np.dtype
    # Emulator frames per agent step (ALE's action repeat), for counting frames; 1 elsewhere.
    frames_per_step: int

    def frame(self) -> np.ndarray:
        """Return [B, *frame_shape]: what the replay store keeps of this step's observation."""
        ...

    def truncated(self) -> np.ndarray:
        """Return [B] bool: True where the last `done` was a time limit, not a terminal state."""
        ...

    def action_planes(self) -> np.ndarray | None:
        """Return [A, P, H, W] float32 drawings of the actions for a residual g, or None."""
        ...

    def symmetries(self) -> list:
        """Return the board symmetries (`games.symmetry.Symmetry`) the rules keep; [] for none."""
        ...

    def get_state(self) -> np.ndarray:
        """Return [B, *state_shape] integers: a copy of every game's whole position."""
        ...

    def set_state(self, state: np.ndarray) -> None:
        """Make the B games the positions `state` [B, *state_shape] that `get_state` gave."""
        ...

    def state_from_observation(self, observation: np.ndarray) -> np.ndarray:
        """Return [N, *state_shape]: the positions that the observations [N, *obs_shape] show."""
        ...


class NoRulesModel(NotImplementedError):
    """The game cannot copy and restore its positions, so no search can play its rules."""

    def __init__(self, game: str) -> None:
        """Name the game that has no rules model."""
        super().__init__(
            f"{game or 'this game'} has no rules model: it cannot copy or restore its positions "
            "(get_state / set_state), which a search over the true rules needs; the numpy board "
            "kernels (games.base.ArrayBoardGame) have one"
        )


class GameDefaults:
    """The `VectorGame` members that most adapters share: one frame per step, no time limits
    of their own, no drawing of actions and no symmetries."""

    frames_per_step: int = 1

    @property
    def frame_shape(self) -> tuple[int, ...]:
        """One stored frame is the observation."""
        return tuple(self.observation_shape)

    @property
    def frame_dtype(self) -> np.dtype:
        """The observation's dtype."""
        return np.dtype(self.observation_dtype)

    def frame(self) -> np.ndarray:
        """Return [B, *observation_shape]: the observation."""
        return self.observation()

    def truncated(self) -> np.ndarray:
        """Return [B] False: games end only in terminal states."""
        return np.zeros(self.num_envs, dtype=bool)

    def action_planes(self) -> np.ndarray | None:
        """None: the network tiles one-hot action planes."""
        return None

    def symmetries(self) -> list:
        """[]: no symmetries declared."""
        return []

    def get_state(self) -> np.ndarray:
        """No rules model: raise `NoRulesModel`."""
        raise NoRulesModel(getattr(self, "name", ""))

    def set_state(self, state: np.ndarray) -> None:
        """No rules model: raise `NoRulesModel`."""
        raise NoRulesModel(getattr(self, "name", ""))

    def state_from_observation(self, observation: np.ndarray) -> np.ndarray:
        """No rules model: raise `NoRulesModel`."""
        raise NoRulesModel(getattr(self, "name", ""))


@runtime_checkable
class BoardVectorGame(VectorGame, Protocol):
    """A two-player board game that also exposes its move history, for opponents and logs."""

    def history(self, index: int) -> list[int]:
        """Return the actions played in game `index` since its last reset."""
        ...

    def is_over(self) -> np.ndarray:
        """Return [B] bool: True where the game has ended and waits for a reset."""
        ...


class ObservationEncoder:
    """Turns one raw environment observation into the network's input for one game.

    The base class is stateless: it passes a raw observation through `encode_fn` and accepts an
    already encoded one as is. Where the environment's own shape `raw_shape` is given, an
    observation of that shape is always encoded, even when the network's shape is the same:
    MinAtar Seaquest's [10, 10, 10] frames are H, W, C from the environment and C, H, W for the
    network, so the shape alone cannot tell them apart. Games whose input needs history (frame
    stacks) subclass it and keep that history until `reset()`.
    """

    def __init__(
        self,
        observation_shape: tuple[int, ...],
        encode_fn: Callable[[np.ndarray], np.ndarray] | None = None,
        game: str = "",
        raw_shape: tuple[int, ...] | None = None,
    ) -> None:
        """Encode raw observations (of shape `raw_shape`, where known) with `encode_fn` into
        `observation_shape`."""
        self.observation_shape = tuple(observation_shape)
        self.encode_fn = encode_fn
        self.game = game
        self.raw_shape = None if raw_shape is None else tuple(raw_shape)

    def is_raw(self, raw: np.ndarray) -> bool:
        """Whether `raw` has the environment's own shape, so that it must be encoded."""
        return self.encode_fn is not None and raw.shape == self.raw_shape

    def reset(self) -> None:
        """Forget any history: a new episode starts."""

    def record_action(self, action: int) -> None:
        """Note the action played after the last observation (for games that stack actions)."""

    def encode(self, raw: np.ndarray) -> np.ndarray:
        """Return the network input [*observation_shape] for one raw or encoded observation."""
        raw = np.asarray(raw)
        if raw.shape == self.observation_shape and not self.is_raw(raw):
            return raw
        if self.encode_fn is not None:
            try:
                out = np.asarray(self.encode_fn(raw))
            except ValueError:
                out = None
            if out is not None and out.shape == self.observation_shape:
                return out
        raise ValueError(
            f"{self.game or 'game'}: an observation of shape {raw.shape} is neither the "
            f"environment's nor the network's {self.observation_shape}"
        )


def reset_mask(mask: np.ndarray | None, num_envs: int) -> np.ndarray:
    """Turn an optional reset mask into a [B] bool array, checking its shape."""
    if mask is None:
        return np.ones(num_envs, dtype=bool)
    mask = np.asarray(mask, dtype=bool)
    if mask.shape != (num_envs,):
        raise ValueError(f"reset mask must have shape ({num_envs},), got {mask.shape}")
    return mask


def check_actions(actions: np.ndarray, num_envs: int) -> np.ndarray:
    """Return `actions` as a [B] int64 array, raising ValueError on a wrong shape or dtype."""
    actions = np.asarray(actions)
    if actions.shape != (num_envs,):
        raise ValueError(f"actions must have shape ({num_envs},), got {actions.shape}")
    if not np.issubdtype(actions.dtype, np.integer):
        raise ValueError(f"actions must be integers, got dtype {actions.dtype}")
    return actions.astype(np.int64, copy=False)


def raise_illegal(game: str, games: np.ndarray, actions: np.ndarray) -> None:
    """Raise the ValueError for illegal actions in the given game indices."""
    shown = ", ".join(f"game {g}: action {a}" for g, a in zip(games[:8], actions[:8], strict=True))
    more = f" (+{len(games) - 8} more)" if len(games) > 8 else ""
    raise ValueError(f"illegal action in {game}: {shown}{more}")


def unknown_name_error(kind: str, name: str, known: Iterable[str]) -> ValueError:
    """Build a ValueError for an unknown name that lists the known ones and the closest match."""
    known = sorted(known)
    close = difflib.get_close_matches(name, known, n=1, cutoff=0.5)
    hint = f"; did you mean {close[0]!r}?" if close else ""
    return ValueError(f"unknown {kind} {name!r}; known: {', '.join(known)}{hint}")


def channels_first(raw: np.ndarray, shape_hwc: tuple[int, ...], dtype: np.dtype) -> np.ndarray:
    """Move the trailing channel axis of [..., H, W, C] pettingzoo planes to [..., C, H, W]."""
    raw = np.asarray(raw)
    if raw.shape[-len(shape_hwc) :] != shape_hwc:
        raise ValueError(
            f"expected a pettingzoo observation of shape [..., {shape_hwc}], got {raw.shape}"
        )
    return np.ascontiguousarray(np.moveaxis(raw, -1, -3), dtype=dtype)


class ArrayBoardGame(GameDefaults):
    """A numpy kernel for two-player games that place one stone a move and win by a line.

    A subclass gives the board size, the lines (tuples of cells) that win, and how an action maps
    to the cell it fills. The board is [B, cells + 1] int8 holding 0 (empty), 1 (first player) or
    2 (second player); the extra last cell stays empty forever, so padded line tables can point
    at it and never match.

    A game's state (`get_state`) is its arrays named in `state_fields` side by side in one int16
    row: the board, the player to move, whether it is over, the winner, the move count, the
    history and whatever a subclass adds, so a copy restored with `set_state` plays on exactly
    as the original would.
    """

    name: str = ""
    num_actions: int = 0
    num_players: int = 2
    rows: int = 0
    cols: int = 0
    observation_dtype: np.dtype = np.dtype(np.int8)
    # Lines through each cell, [cells, L, K] cell indices, padded with the sentinel cell.
    cell_lines: np.ndarray
    # The per-game arrays ([B, ...] attributes) that make up a game's state, in state order.
    state_fields: tuple[str, ...] = ("_board", "_to_play", "_over", "_winner", "_moves", "_history")

    def __init__(self, num_envs: int, seed: int = 0) -> None:
        """Create `num_envs` games at the start position; the games are deterministic."""
        if num_envs < 1:
            raise ValueError(f"num_envs must be at least 1, got {num_envs}")
        self.num_envs = num_envs
        self.num_cells = self.rows * self.cols
        self.max_moves = self.num_cells
        self.observation_shape = (2, self.rows, self.cols)
        self.seed = seed
        self._board = np.zeros((num_envs, self.num_cells + 1), dtype=np.int8)
        self._to_play = np.zeros(num_envs, dtype=np.int8)
        self._over = np.zeros(num_envs, dtype=bool)
        self._winner = np.full(num_envs, -1, dtype=np.int8)
        self._moves = np.zeros(num_envs, dtype=np.int64)
        self._history = np.full((num_envs, self.max_moves), -1, dtype=np.int16)

    def reset(self, mask: np.ndarray | None = None, seed: int | None = None) -> None:
        """Reset all games, or those where `mask` [B] is True; `seed` is unused (no chance)."""
        m = reset_mask(mask, self.num_envs)
        self._board[m] = 0
        self._to_play[m] = 0
        self._over[m] = False
        self._winner[m] = -1
        self._moves[m] = 0
        self._history[m] = -1
        self._reset_extra(m)

    def observation(self) -> np.ndarray:
        """Return [B, 2, rows, cols] int8: plane 0 the mover's stones, plane 1 the opponent's."""
        board = self._board[:, : self.num_cells]
        mine = (self._to_play + 1)[:, None]
        obs = np.empty((self.num_envs, 2, self.num_cells), dtype=np.int8)
        obs[:, 0] = board == mine
        obs[:, 1] = (board != 0) & (board != mine)
        return obs.reshape(self.num_envs, *self.observation_shape)

    def legal_mask(self) -> np.ndarray:
        """Return the [B, A] bool legal-action mask; all False for finished games."""
        return self._legal_all() & ~self._over[:, None]

    def to_play(self) -> np.ndarray:
        """Return the [B] int8 index of the player to move (0 moves first)."""
        return self._to_play.copy()

    def is_over(self) -> np.ndarray:
        """Return [B] bool: True where the game has ended and waits for a reset."""
        return self._over.copy()

    def winner(self) -> np.ndarray:
        """Return [B] int8: the winning player of a finished game, -1 for a draw or a live game."""
        return self._winner.copy()

    def history(self, index: int) -> list[int]:
        """Return the actions played in game `index` since its last reset."""
        return self._history[index, : self._moves[index]].tolist()

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Play `actions` [B]; return (reward of the mover [B] float32, done [B] bool)."""
        actions = check_actions(actions, self.num_envs)
        reward = np.zeros(self.num_envs, dtype=np.float32)
        done = np.zeros(self.num_envs, dtype=bool)
        idx = np.flatnonzero(~self._over)
        if idx.size == 0:
            return reward, done
        act = actions[idx]
        in_range = (act >= 0) & (act < self.num_actions)
        cells = self._target_cells(idx, np.where(in_range, act, 0))
        bad = ~in_range | (cells < 0)
        if bad.any():
            raise_illegal(self.name, idx[bad], act[bad])

        piece = (self._to_play[idx] + 1).astype(np.int8)
        self._board[idx, cells] = piece
        self._after_place(idx, act)
        # Only a line through the new stone can be new: earlier lines would have ended the game.
        lines = self.cell_lines[cells]
        win = (self._board[idx[:, None, None], lines] == piece[:, None, None]).all(-1).any(-1)
        self._history[idx, self._moves[idx]] = act
        self._moves[idx] += 1
        ended = win | (self._moves[idx] == self.num_cells)

        reward[idx] = win
        done[idx] = ended
        self._over[idx] = ended
        self._winner[idx[win]] = self._to_play[idx[win]]
        self._to_play[idx] ^= 1
        return reward, done

    def render(self, index: int) -> str:
        """Return the board of game `index` ('x' moved first) and a status line."""
        grid = self._board[index, : self.num_cells].reshape(self.rows, self.cols)
        lines = self._render_rows(grid)
        if self._over[index]:
            w = int(self._winner[index])
            status = "draw" if w < 0 else f"{'xo'[w]} won"
        else:
            status = f"{'xo'[int(self._to_play[index])]} to play"
        return "\n".join([*lines, status])

    @property
    def state_shape(self) -> tuple[int]:
        """(W,): the int16 numbers of one game's state."""
        return (sum(int(np.prod(getattr(self, f).shape[1:])) for f in self.state_fields),)

    def get_state(self) -> np.ndarray:
        """Return [B, W] int16: every game's position, move count and history."""
        b = self.num_envs
        return np.concatenate(
            [getattr(self, f).reshape(b, -1).astype(np.int16) for f in self.state_fields], axis=1
        )

    def set_state(self, state: np.ndarray) -> None:
        """Make the B games the positions `state` [B, W] that `get_state` gave."""
        state = np.asarray(state)
        if state.shape != (self.num_envs, *self.state_shape):
            raise ValueError(
                f"{self.name} state must have shape ({self.num_envs}, {self.state_shape[0]}), "
                f"got {state.shape}"
            )
        start = 0
        for f in self.state_fields:
            array = getattr(self, f)
            width = int(np.prod(array.shape[1:]))
            array[...] = state[:, start : start + width].reshape(array.shape)
            start += width

    def state_from_observation(self, observation: np.ndarray) -> np.ndarray:
        """Return [N, W]: the positions that observations [N, 2, rows, cols] from the side to move
        show. The first player moves whenever both have as many stones; the move order is
        unknown, so the history holds -1s (only `history()` reads it)."""
        obs = np.asarray(observation)
        n = len(obs)
        if obs.shape[1:] != self.observation_shape:
            shape = ", ".join(map(str, self.observation_shape))
            raise ValueError(
                f"{self.name} observations must have shape [N, {shape}], got {list(obs.shape)}"
            )
        if n == 0:
            return np.zeros((0, *self.state_shape), np.int16)
        mine = obs[:, 0].reshape(n, -1) != 0
        theirs = obs[:, 1].reshape(n, -1) != 0
        lead = theirs.sum(1) - mine.sum(1)
        if ((lead != 0) & (lead != 1)).any() or (mine & theirs).any():
            raise ValueError(f"observations that are no {self.name} position from the side to move")
        positions = type(self)(n, self.seed)
        to_play = lead.astype(np.int8)
        positions._board[:, : self.num_cells] = (
            mine * (to_play + 1)[:, None] + theirs * (2 - to_play)[:, None]
        )
        positions._to_play[:] = to_play
        positions._moves[:] = (mine | theirs).sum(1)
        lines = self.cell_lines.reshape(-1, self.cell_lines.shape[-1])
        stones = positions._board[:, lines]
        for player in (1, 2):
            won = (stones == player).all(-1).any(-1)
            positions._winner[won] = player - 1
        positions._over[:] = (positions._winner >= 0) | (positions._moves == self.num_cells)
        positions._derive_extra()
        return positions.get_state()

    # Subclass hooks.

    def _legal_all(self) -> np.ndarray:
        """Return the [B, A] legality by board content alone."""
        raise NotImplementedError

    def _target_cells(self, idx: np.ndarray, act: np.ndarray) -> np.ndarray:
        """Return the cell each action fills in games `idx`, or -1 where it is illegal."""
        raise NotImplementedError

    def _after_place(self, idx: np.ndarray, act: np.ndarray) -> None:
        """Update any extra state after stones were placed."""

    def _reset_extra(self, mask: np.ndarray) -> None:
        """Reset any extra state of the games in `mask`."""

    def _derive_extra(self) -> None:
        """Recompute any extra state from the boards (positions built from observations)."""

    def _render_rows(self, grid: np.ndarray) -> list[str]:
        """Return the text rows of one [rows, cols] board."""
        raise NotImplementedError


def line_table(lines: list[tuple[int, ...]], num_cells: int) -> np.ndarray:
    """Build the [cells, L, K] table of the lines through each cell, padded with the sentinel."""
    per_cell = [[line for line in lines if c in line] for c in range(num_cells)]
    width = max(len(p) for p in per_cell)
    k = len(lines[0])
    table = np.full((num_cells, width, k), num_cells, dtype=np.int64)
    for c, ls in enumerate(per_cell):
        if ls:
            table[c, : len(ls)] = ls
    return table
