"""A generic `VectorGame` over B pettingzoo classic AEC environments (`backend="pettingzoo"`).

It works for any pettingzoo two-player board env whose observation is a dict with an
`observation` [H, W, C] array (already from the side to move) and an `action_mask` [A]. The
known names are in `SPECS`; any pettingzoo registry id (e.g. `"classic/go-v6"`, built with
`pettingzoo.make("aec", id)`) or importable module with an `env()` function works too.

Facts this adapter relies on (checked in the source of pettingzoo 1.27 and again in 1.28):

- `last()` returns cumulative rewards, so the loser sees -1 before the winner sees +1; we read
  the mover's reward as `env.rewards[mover]` right after its step.
- The action mask is not cleared on the terminal step; we clear it for finished games.
- An illegal move would end the game with -1 for the mover; we raise `ValueError` instead,
  before stepping any game.
- Go keeps its board size in module globals (`go_base.N` and friends), so a 9x9 and a 19x19
  go env in one process interfere; we re-apply this game's size before every reset and step.
- Go and chess have no move cap of their own; reaching `max_moves` ends a game as a draw
  (reward 0), like a truncation. Defaults follow the MuZero pseudocode's configs: chess 512,
  go 2 N^2 (its 722 at 19x19; 162 at 9x9 is our extrapolation).

Speed at B=256 on this 2-core machine (`python scripts/bench_games.py`, three runs on a shared CPU):
tic-tac-toe 13-18k moves/s, connect four 8-12k moves/s; the numpy kernels in `games.tictactoe`
and `games.connect_four` are ~100x faster (1.6-1.8M and 1.0-1.3M moves/s).
"""

from __future__ import annotations

import importlib
import os
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from games.base import (
    GameDefaults,
    check_actions,
    raise_illegal,
    reset_mask,
    unknown_name_error,
)

# pygame (imported by pettingzoo's classic envs) prints a banner on import otherwise.
os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")


def _render_tictactoe(raw: Any) -> list[str]:
    sq = raw.board.squares
    return [" ".join(".xo"[sq[c * 3 + r]] for c in range(3)) for r in range(3)]


def _render_connect_four(raw: Any) -> list[str]:
    b = raw.board
    return [" ".join(".xo"[b[r * 7 + c]] for c in range(7)) for r in range(6)]


def _render_go(raw: Any) -> list[str]:
    # go_base boards hold 1 for black (first player), -1 for white, 0 for empty.
    return [" ".join({1: "x", -1: "o"}.get(int(v), ".") for v in row) for row in raw._go.board]


def _render_chess(raw: Any) -> list[str]:
    return str(raw.board).splitlines()


@dataclass(frozen=True)
class EnvSpec:
    """How to build and describe one pettingzoo board env."""

    env_id: str  # a pettingzoo registry id, or a dotted module path with an `env()` function
    kwargs: dict[str, Any] = field(default_factory=dict)
    max_moves: Callable[[dict[str, Any]], int] = lambda kw: 10_000
    render: Callable[[Any], list[str]] | None = None


# Tic-tac-toe and connect four keep their versions: our numpy kernels are tested move for move
# against exactly these, so a new version should fail those tests, not pass unseen. Go and chess
# run only through this adapter and take the newest installed version (an unversioned id):
# pettingzoo 1.28 replaced go-v5 with go-v6 (drawn games' rewards fixed) and dropped v5.
SPECS: dict[str, EnvSpec] = {
    "tictactoe": EnvSpec("classic/tictactoe-v3", {}, lambda kw: 9, _render_tictactoe),
    "connect_four": EnvSpec("classic/connect_four-v3", {}, lambda kw: 42, _render_connect_four),
    "go": EnvSpec(
        "classic/go",
        {"board_size": 9, "komi": 7.5},
        lambda kw: 2 * kw["board_size"] ** 2,
        _render_go,
    ),
    "chess": EnvSpec("classic/chess", {}, lambda kw: 512, _render_chess),
}


def encode_observation(raw: np.ndarray) -> np.ndarray:
    """Turn a pettingzoo [..., H, W, C] observation into our channels-first [..., C, H, W] one."""
    raw = np.asarray(raw)
    return np.ascontiguousarray(np.moveaxis(raw, -1, -3))


def _build_env(env_id: str, kwargs: dict[str, Any]) -> Any:
    """Build one AEC env from a registry id or a module path."""
    if "/" in env_id:
        import pettingzoo

        return pettingzoo.make("aec", env_id, **kwargs)
    return importlib.import_module(env_id).env(**kwargs)


class PettingZooBoardGame(GameDefaults):
    """B pettingzoo AEC board envs stepped in lockstep behind the `VectorGame` interface."""

    num_players = 2

    def __init__(
        self,
        game: str,
        num_envs: int,
        seed: int = 0,
        max_moves: int | None = None,
        **env_kwargs: Any,
    ) -> None:
        """Build `num_envs` envs of `game`: a `SPECS` name, a registry id or a module path."""
        if num_envs < 1:
            raise ValueError(f"num_envs must be at least 1, got {num_envs}")
        if game in SPECS:
            spec = SPECS[game]
        elif "/" in game or "." in game:
            spec = EnvSpec(game)
        else:
            raise unknown_name_error("pettingzoo game", game, SPECS)
        kwargs = {**spec.kwargs, **env_kwargs}
        self.name = game
        self.num_envs = num_envs
        self.seed = seed
        self.max_moves = int(max_moves if max_moves is not None else spec.max_moves(kwargs))
        self._spec = spec
        self._envs = [_build_env(spec.env_id, kwargs) for _ in range(num_envs)]
        env0 = self._envs[0]
        self._is_go = type(env0.unwrapped).__module__.startswith("pettingzoo.classic.go")
        self._agents = list(env0.possible_agents)
        space = env0.observation_space(self._agents[0])["observation"]
        h, w, c = space.shape
        self.observation_shape = (c, h, w)
        self.observation_dtype = np.dtype(space.dtype)
        self.num_actions = int(env0.action_space(self._agents[0]).n)

        self._obs = np.zeros((num_envs, *self.observation_shape), dtype=self.observation_dtype)
        self._mask = np.zeros((num_envs, self.num_actions), dtype=bool)
        self._to_play = np.zeros(num_envs, dtype=np.int8)
        self._over = np.zeros(num_envs, dtype=bool)
        self._moves = np.zeros(num_envs, dtype=np.int64)
        self._history: list[list[int]] = [[] for _ in range(num_envs)]
        self.reset(seed=seed)

    @property
    def envs(self) -> list[Any]:
        """The wrapped pettingzoo envs, one per game (read them, do not step them)."""
        return self._envs

    def _ensure_globals(self) -> None:
        if self._is_go:
            from pettingzoo.classic.go import go_base

            raw = self._envs[0].unwrapped
            if go_base.N != raw._N:
                raw._overwrite_go_global_variables(raw._N)

    def _refresh(self, i: int) -> None:
        env = self._envs[i]
        agent = env.agent_selection
        obs = env.observe(agent)
        self._obs[i] = np.moveaxis(obs["observation"], -1, 0)
        self._mask[i] = np.asarray(obs["action_mask"], dtype=bool) & (not self._over[i])
        self._to_play[i] = self._agents.index(agent)

    def reset(self, mask: np.ndarray | None = None, seed: int | None = None) -> None:
        """Reset all games, or those where `mask` [B] is True; game i gets seed `seed + i`."""
        self._ensure_globals()
        for i in np.flatnonzero(reset_mask(mask, self.num_envs)):
            self._envs[i].reset(seed=None if seed is None else seed + int(i))
            self._over[i] = False
            self._moves[i] = 0
            self._history[i] = []
            self._refresh(i)

    def observation(self) -> np.ndarray:
        """Return [B, C, H, W] observations from the side to move."""
        return self._obs.copy()

    def legal_mask(self) -> np.ndarray:
        """Return the [B, A] bool mask from pettingzoo's `action_mask`; all False once over."""
        return self._mask.copy()

    def to_play(self) -> np.ndarray:
        """Return the [B] int8 index (in `possible_agents`) of the agent to move."""
        return self._to_play.copy()

    def is_over(self) -> np.ndarray:
        """Return [B] bool: True where the game has ended and waits for a reset."""
        return self._over.copy()

    def history(self, index: int) -> list[int]:
        """Return the actions played in game `index` since its last reset."""
        return list(self._history[index])

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Play `actions` [B]; return (reward of the mover [B] float32, done [B] bool)."""
        actions = check_actions(actions, self.num_envs)
        reward = np.zeros(self.num_envs, dtype=np.float32)
        done = np.zeros(self.num_envs, dtype=bool)
        idx = np.flatnonzero(~self._over)
        act = actions[idx]
        in_range = (act >= 0) & (act < self.num_actions)
        bad = ~in_range | ~self._mask[idx, np.where(in_range, act, 0)]
        if bad.any():
            raise_illegal(self.name, idx[bad], act[bad])
        self._ensure_globals()
        for i, a in zip(idx.tolist(), act.tolist(), strict=True):
            env = self._envs[i]
            mover = env.agent_selection
            env.step(a)
            reward[i] = env.rewards[mover]
            self._history[i].append(a)
            self._moves[i] += 1
            ended = (
                any(env.terminations.values())
                or any(env.truncations.values())
                or self._moves[i] >= self.max_moves
            )
            done[i] = ended
            self._over[i] = ended
            self._refresh(i)
        return reward, done

    def render(self, index: int) -> str:
        """Return a text board of game `index` and a status line."""
        env = self._envs[index]
        if self._spec.render is not None:
            rows = self._spec.render(env.unwrapped)
        else:
            obs = self._obs[index]
            rows = [
                " ".join("x" if a else "o" if b else "." for a, b in zip(ra, rb, strict=True))
                for ra, rb in zip(obs[0], obs[1], strict=True)
            ]
        if self._over[index]:
            status = "over: " + ", ".join(f"{a} {env.rewards[a]:+g}" for a in self._agents)
        else:
            status = f"{env.agent_selection} to play"
        return "\n".join([*rows, status])
