"""Game adapters: vectorised board games (numpy kernels and pettingzoo), single-agent gymnasium
envs (classic control, MinAtar, ALE Atari) and baseline opponents.

`make(name, num_envs)` builds a `VectorGame`; `backend="auto"` picks the numpy kernel where one
exists (tic-tac-toe, connect four) and pettingzoo otherwise (go, chess). A gymnasium id
(`CartPole-v1`, `MinAtar/Breakout-v0`, `ALE/Breakout-v5`) gives a `GymnasiumGame`; its options
(frame_skip, sticky_action_prob, noop_max, ...) go in `env_kwargs`.
"""

from __future__ import annotations

from typing import Any

from games.base import BoardVectorGame, ObservationEncoder, VectorGame, unknown_name_error
from games.registry import BOARD_GAMES, GameSpec, known_names, lookup, register, spec

__all__ = [
    "BACKENDS",
    "BOARD_GAMES",
    "BoardVectorGame",
    "GameSpec",
    "ObservationEncoder",
    "VectorGame",
    "lookup",
    "make",
    "observation_encoder",
    "register",
    "spec",
]

BACKENDS = ("auto", "fast", "pettingzoo", "gymnasium")


def make(
    name: str, num_envs: int, seed: int = 0, backend: str = "auto", **env_kwargs: Any
) -> VectorGame:
    """Build `num_envs` games of `name`; `env_kwargs` go to pettingzoo (e.g. go's board_size)."""
    game = lookup(name)
    if game is None:
        raise unknown_name_error("game", name, known_names())
    if backend not in BACKENDS:
        raise unknown_name_error("backend", backend, BACKENDS)
    chosen = game.backends[0] if backend == "auto" else backend
    if chosen not in game.backends:
        raise ValueError(
            f"game {name!r} has no {chosen!r} backend; it has: {', '.join(game.backends)}"
        )
    if chosen == "gymnasium":
        from games.gym_env import GymnasiumGame

        return GymnasiumGame(name, num_envs, seed=seed, **env_kwargs)
    if chosen == "fast":
        if env_kwargs:
            raise ValueError(f"the fast {name} backend takes no options, got {sorted(env_kwargs)}")
        return game.kernel(num_envs, seed=seed)
    from games.pettingzoo_board import PettingZooBoardGame

    return PettingZooBoardGame(name, num_envs, seed=seed, **env_kwargs)


def observation_encoder(name: str, observation_shape: tuple[int, ...]) -> ObservationEncoder:
    """The encoder from `name`'s environment observations to network inputs of that shape."""
    if name not in BOARD_GAMES:
        raise unknown_name_error("game", name, BOARD_GAMES)
    return ObservationEncoder(observation_shape, BOARD_GAMES[name].encode_observation, name)
