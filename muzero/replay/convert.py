"""A directory of gymnasium-style episodes (`.npz` files) to an MCAP store that the
learner (`muzero train --offline`) and `muzero replay` read like any run's.

One file is one episode, with arrays
    observations [T or T + 1, *frame_shape]   the observation before each action (a last one
                                             after the final action is dropped)
    actions [T]                              ints in [0, num_actions)
    rewards [T]                              the reward after each action
and optionally
    terminated, truncated [T] or []          gymnasium's flags; only the last step may be set.
                                             The episode terminated where `terminated` says
                                             so, else where `truncated` is absent or unset.
    policy [T, num_actions]                  a distribution per step; absent: the one-hot of
                                             the action taken (reanalyse replaces it)
    values [T]                               a value per step; absent: 0

A file that breaks these rules is named with what is wrong and skipped; the rest are written.
"""

from __future__ import annotations

import os
import shutil
import tempfile
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TextIO

import numpy as np

from muzero.replay.records import GameRecord

# Episodes per write: one MCAP chunk and one flush each.
_WRITE_BATCH = 256


class ConvertError(ValueError):
    """The episodes cannot be converted as asked; the message names the path."""


@dataclass(frozen=True)
class GameShape:
    """What an episode must fit: the game's name, frames and actions."""

    name: str
    frame_shape: tuple[int, ...]
    frame_dtype: np.dtype
    num_actions: int


@dataclass
class ConvertResult:
    """What `convert_episodes` wrote and what it skipped."""

    episodes: int = 0
    steps: int = 0
    skipped: list[str] = field(default_factory=list)  # one line per file: path: what is wrong


def game_shape(name: str) -> GameShape:
    """The shapes of game `name`, from one copy of it; ConvertError for an unknown or two-player
    game."""
    import games

    if games.lookup(name) is None:
        known = ", ".join(games.known_names())
        raise ConvertError(f"--game {name}: unknown game (known: {known}, or a gymnasium id)")
    if not games.spec(name).single_agent:
        raise ConvertError(
            f"--game {name}: a two-player game; episodes converted here are single-agent"
        )
    try:
        probe = games.make(name, num_envs=1, seed=0)
    except Exception as e:  # a gymnasium id that gymnasium cannot make
        raise ConvertError(f"--game {name}: cannot make the game: {e}") from e
    return GameShape(
        name, tuple(probe.frame_shape), np.dtype(probe.frame_dtype), int(probe.num_actions)
    )


def _flag(arrays: Mapping[str, np.ndarray], name: str, steps: int) -> bool:
    """Gymnasium's terminated or truncated flag of the episode's end (False when absent)."""
    if name not in arrays:
        return False
    flag = np.asarray(arrays[name]).astype(bool).reshape(-1)
    if flag.size not in (1, steps):
        raise ValueError(f"{name} has {flag.size} entries, actions has {steps}")
    early = np.flatnonzero(flag[:-1])
    if early.size:
        raise ValueError(
            f"{name} is set at step {int(early[0])} before the last step (one episode per file)"
        )
    return bool(flag[-1])


def episode_record(arrays: Mapping[str, np.ndarray], game_id: str, shape: GameShape) -> GameRecord:
    """The game record of one episode's arrays; ValueError naming what is wrong with them."""
    for name in ("observations", "actions", "rewards"):
        if name not in arrays:
            raise ValueError(f"missing array {name!r} (has {', '.join(sorted(arrays)) or 'none'})")
    actions = np.asarray(arrays["actions"])
    if actions.ndim != 1 or actions.size == 0:
        raise ValueError(f"actions must be 1-D [T] with T >= 1, got shape {list(actions.shape)}")
    steps = actions.size
    if actions.dtype.kind not in "iu" and not (
        actions.dtype.kind == "f" and np.all(np.mod(actions, 1) == 0)
    ):
        raise ValueError(f"actions must be integers, got dtype {actions.dtype}")
    if actions.min() < 0 or actions.max() >= shape.num_actions:
        bad = int(np.flatnonzero((actions < 0) | (actions >= shape.num_actions))[0])
        raise ValueError(
            f"action {actions[bad]} at step {bad} out of range [0, {shape.num_actions}) of "
            f"{shape.name}"
        )
    observations = np.asarray(arrays["observations"])
    if len(observations) not in (steps, steps + 1):
        raise ValueError(
            f"observations has {len(observations)} steps, actions has {steps} (expected T or T + 1)"
        )
    if tuple(observations.shape[1:]) != shape.frame_shape:
        raise ValueError(
            f"observations of shape {list(observations.shape[1:])} per step; {shape.name} has "
            f"{list(shape.frame_shape)}"
        )
    if not np.can_cast(observations.dtype, shape.frame_dtype, "same_kind"):
        raise ValueError(
            f"observations of dtype {observations.dtype}; {shape.name} stores {shape.frame_dtype}"
        )
    rewards = np.asarray(arrays["rewards"], np.float64)
    if rewards.shape != (steps,):
        raise ValueError(f"rewards has shape {list(rewards.shape)}, expected [{steps}]")
    if not np.isfinite(rewards).all():
        raise ValueError("rewards has a value that is not finite")
    # A time limit's cut is not the episode's end (docs/design.md: time limits are truncations).
    terminated = True
    if "terminated" in arrays:
        terminated = _flag(arrays, "terminated", steps)
        _flag(arrays, "truncated", steps)  # checked all the same
    elif "truncated" in arrays:
        terminated = not _flag(arrays, "truncated", steps)
    if "policy" in arrays:
        policy = np.asarray(arrays["policy"], np.float64)
        if policy.shape != (steps, shape.num_actions):
            raise ValueError(
                f"policy has shape {list(policy.shape)}, expected [{steps}, {shape.num_actions}]"
            )
        sums = policy.sum(1)
        if not np.isfinite(policy).all() or (policy < 0).any() or np.abs(sums - 1).max() > 1e-3:
            raise ValueError("policy rows must be distributions (non-negative, summing to 1)")
        policy = policy / sums[:, None]
    else:
        policy = np.eye(shape.num_actions)[actions]
    values = np.zeros(steps)
    if "values" in arrays:
        values = np.asarray(arrays["values"], np.float64)
        if values.shape != (steps,) or not np.isfinite(values).all():
            raise ValueError(f"values must be [{steps}] finite numbers, got {list(values.shape)}")
    return GameRecord(
        observations=observations[:steps].astype(shape.frame_dtype),
        actions=actions.astype(np.int64),
        rewards=rewards.astype(np.float32),
        to_play=np.zeros(steps, np.int8),
        legal_masks=np.ones((steps, shape.num_actions), np.bool_),
        root_values=values.astype(np.float32),
        policy_targets=policy.astype(np.float32),
        game_id=game_id,
        game=shape.name,
        terminated=terminated,
        episode_return=float(rewards.sum()),
    )


def read_episode(path: Path, game_id: str, shape: GameShape) -> GameRecord:
    """The record of one `.npz` episode file; ValueError naming what is wrong with it."""
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {name: data[name] for name in data.files}
    except Exception as e:  # zipfile, pickle and format errors alike: not a usable .npz
        raise ValueError(f"not a readable .npz file ({type(e).__name__}: {e})") from e
    record = episode_record(arrays, game_id, shape)
    record.created = path.stat().st_mtime
    return record


def convert_episodes(
    directory: str | os.PathLike[str],
    out: str | os.PathLike[str],
    game: str | GameShape,
    progress: TextIO | None = None,
    progress_seconds: float = 2.0,
) -> ConvertResult:
    """Write every usable episode of `directory`'s `.npz` files to the store file `out`.

    Skipped files are listed in the result (and on `progress` as they come); a progress line
    goes there every `progress_seconds`. ConvertError when `out` exists or no episode is usable.
    """
    from muzero import __version__
    from muzero.replay.store import SEGMENT_SUFFIX, GameWriter

    directory, out = Path(directory), Path(out)
    shape = game if isinstance(game, GameShape) else game_shape(game)
    if not directory.is_dir():
        raise ConvertError(f"{directory}: not a directory")
    if not out.name.endswith(SEGMENT_SUFFIX):
        raise ConvertError(f"{out}: the store file must end in {SEGMENT_SUFFIX}")
    if out.exists():
        raise ConvertError(f"{out}: already exists; remove it or choose another name")
    files = sorted(p for p in directory.iterdir() if p.suffix == ".npz" and p.is_file())
    if not files:
        raise ConvertError(f"{directory}: no .npz episode files")
    out.parent.mkdir(parents=True, exist_ok=True)
    result = ConvertResult()
    metadata = {"game": shape.name, "source": str(directory.resolve()), "code_version": __version__}
    # The writer names its segments; the one segment is renamed to `out` once complete.
    work = Path(tempfile.mkdtemp(prefix=".convert-", dir=out.parent))
    try:
        writer = GameWriter(work, "convert", metadata, games_per_segment=len(files) + 1)
        pending: list[GameRecord] = []
        last = time.monotonic()
        for i, path in enumerate(files, 1):
            try:
                pending.append(read_episode(path, f"{directory.name}-{path.stem}", shape))
            except ValueError as e:
                result.skipped.append(f"{path}: {e}; skipped")
                if progress is not None:
                    print(f"warning: {result.skipped[-1]}", file=progress)
            if len(pending) >= _WRITE_BATCH or i == len(files):
                writer.write_many(pending)
                result.episodes += len(pending)
                result.steps += sum(r.length for r in pending)
                pending = []
            if progress is not None and time.monotonic() - last >= progress_seconds:
                last = time.monotonic()
                print(f"converting: {i} of {len(files)} files", file=progress, flush=True)
        writer.close()
        if not result.episodes:
            raise ConvertError(
                f"{directory}: no usable episode in {len(files)} file(s); first: "
                f"{result.skipped[0]}"
            )
        (segment,) = writer.finished_paths
        os.replace(segment, out)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return result
