"""Network inputs built from histories: the last S frames and the S actions that led to them.

MuZero's Atari input (FIDELITY 1.5) is the last 32 frames plus the 32 actions that led to them,
each action a plane of value a/18. Only single frames are stored (one per step); these stacks are
assembled when acting (`FrameStack`, a rolling history per game) and when sampling from the
replay buffer (`stack_from_flat`), by the one function `assemble`, so both see the same input.

Layout of a stacked observation [S*C + S, H, W], oldest first: the S frames' C channels, then S
action planes. Frame j's action plane holds the action taken just before frame j, i.e. the one
that led to it. Before the start of an episode frames and action planes are zero. To keep the
stacks as small as the frames (uint8: a 1024 x 128 x 96 x 96 batch is 1.2 GB, 4.8 GB as float32),
action planes hold the raw action index; the network multiplies channels by `input_scale`
(1/255 for uint8 frames, 1/A for action planes) on the device.
"""

from __future__ import annotations

import numpy as np


def stacked_shape(frame_shape: tuple[int, ...], stack: int) -> tuple[int, ...]:
    """The network's observation shape for frames [C, H, W] and a history of `stack` (1: as is)."""
    if stack <= 1:
        return tuple(frame_shape)
    if len(frame_shape) != 3:
        raise ValueError(f"game.stack_frames > 1 needs [C, H, W] frames, got {frame_shape}")
    c, h, w = frame_shape
    return (stack * c + stack, h, w)


def input_scale(
    frame_shape: tuple[int, ...], frame_dtype: np.dtype, stack: int, num_actions: int
) -> np.ndarray | None:
    """Per-channel factors [C_in] that bring a (stacked) observation to [0, 1], or None for 1."""
    if np.dtype(frame_dtype) != np.uint8 and stack <= 1:
        return None
    frame = 1.0 / 255.0 if np.dtype(frame_dtype) == np.uint8 else 1.0
    if stack <= 1:
        return np.full(frame_shape[0], frame, np.float32) if len(frame_shape) == 3 else None
    c = frame_shape[0]
    return np.concatenate(
        [np.full(stack * c, frame, np.float32), np.full(stack, 1.0 / num_actions, np.float32)]
    )


def assemble(frames: np.ndarray, actions: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Stack frames [N, S, C, H, W] and actions [N, S] (the one before each frame) into
    [N, S*C + S, H, W]; `valid` [N, S, 2] marks real frames (0) and real actions (1)."""
    n, s, c, h, w = frames.shape
    dtype = np.uint8 if frames.dtype in (np.uint8, np.bool_) else np.float32
    out = np.zeros((n, s * c + s, h, w), dtype)
    f = np.where(valid[:, :, 0, None, None, None], frames, 0).astype(dtype, copy=False)
    out[:, : s * c] = f.reshape(n, s * c, h, w)
    a = np.where(valid[:, :, 1], actions, 0).astype(dtype, copy=False)
    out[:, s * c :] = a[:, :, None, None]
    return out


def stack_from_flat(
    frames: np.ndarray, actions: np.ndarray, index: np.ndarray, offset: np.ndarray, stack: int
) -> np.ndarray:
    """Stacks for positions `index` [N] of flat per-step arrays frames [M, C, H, W], actions [M].

    `offset` [N] is each position's step within its record: history never reaches further back
    than the record's first step (older frames and the action before step 0 count as absent).
    """
    back = np.arange(stack - 1, -1, -1)  # [S]: how many steps before the position, oldest first
    pos = index[:, None] - back[None, :]  # [N, S]
    frame_ok = back[None, :] <= offset[:, None]
    action_ok = back[None, :] + 1 <= offset[:, None]
    safe = np.clip(pos, 0, len(frames) - 1)
    prev = np.clip(pos - 1, 0, len(frames) - 1)
    valid = np.stack([frame_ok, action_ok], axis=-1)
    return assemble(frames[safe], actions[prev], valid)


class History:
    """Rolling histories of the last S frames and actions of B games; `stacked()` is the input."""

    def __init__(self, num_games: int, stack: int, frame_shape: tuple[int, ...], dtype) -> None:
        """Empty histories for `num_games` games of frames `frame_shape`."""
        self.stack = stack
        self._frames = np.zeros((num_games, stack, *frame_shape), dtype)
        self._actions = np.zeros((num_games, stack), np.int64)
        self._count = np.zeros(num_games, np.int64)  # frames seen in the current episode

    def push(self, mask: np.ndarray, frame: np.ndarray, action: np.ndarray, fresh: bool) -> None:
        """Append frames [B, ...] and the actions [B] that led to them where `mask` [B] is set;
        `fresh` starts those games' histories anew (an episode start)."""
        idx = np.flatnonzero(mask)
        if fresh:
            self._frames[idx] = 0
            self._actions[idx] = 0
            self._count[idx] = 0
        self._frames[idx, :-1] = self._frames[idx, 1:]
        self._actions[idx, :-1] = self._actions[idx, 1:]
        self._frames[idx, -1] = frame[idx]
        self._actions[idx, -1] = action[idx]
        self._count[idx] += 1

    def stacked(self) -> np.ndarray:
        """Stacked histories [B, S*C + S, H, W]."""
        back = np.arange(self.stack - 1, -1, -1)
        frame_ok = back[None, :] < self._count[:, None]
        action_ok = back[None, :] + 1 < self._count[:, None]
        return assemble(self._frames, self._actions, np.stack([frame_ok, action_ok], axis=-1))


class FrameStack:
    """A `VectorGame` wrapper whose `observation()` is the stacked history of every game.

    The wrapped game's single frames stay available as `frame()` (what the store keeps) and its
    shape as `frame_shape`; everything else is passed through.
    """

    def __init__(self, game, stack: int):
        self.game = game
        self.stack = stack
        self.frame_shape = tuple(game.observation_shape)
        self.frame_dtype = np.dtype(game.observation_dtype)
        self.observation_shape = stacked_shape(self.frame_shape, stack)
        self.observation_dtype = np.dtype(
            np.uint8 if self.frame_dtype in (np.uint8, np.bool_) else np.float32
        )
        b = game.num_envs
        self._history = History(b, stack, self.frame_shape, self.frame_dtype)
        self._history.push(np.ones(b, bool), game.observation(), np.zeros(b, np.int64), fresh=True)

    def __getattr__(self, name: str):
        return getattr(self.game, name)

    def frame(self) -> np.ndarray:
        """The wrapped game's current frames [B, *frame_shape]."""
        return self.game.observation()

    def observation(self) -> np.ndarray:
        """Stacked histories [B, S*C + S, H, W]."""
        return self._history.stacked()

    def reset(self, mask: np.ndarray | None = None, seed: int | None = None) -> None:
        """Reset the games in `mask` and start their histories afresh."""
        self.game.reset(mask, seed)
        m = np.ones(self.game.num_envs, bool) if mask is None else np.asarray(mask, bool)
        self._history.push(
            m, self.game.observation(), np.zeros(self.game.num_envs, np.int64), fresh=True
        )

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Step the wrapped game and push the new frames and the actions that led to them."""
        live = ~self.game.is_over()
        reward, done = self.game.step(actions)
        self._history.push(
            live, self.game.observation(), np.asarray(actions, np.int64), fresh=False
        )
        return reward, done
