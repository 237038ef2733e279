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

__all__ = [
    "BACKENDS",
    "GAMES",
    "BoardVectorGame",
    "ObservationEncoder",
    "VectorGame",
    "make",
    "observation_encoder",
]

# name -> backends it has; the first is what "auto" picks.
GAMES: dict[str, tuple[str, ...]] = {
    "tictactoe": ("fast", "pettingzoo"),
    "connect_four": ("fast", "pettingzoo"),
    "go": ("pettingzoo",),
    "chess": ("pettingzoo",),
}
BACKENDS = ("auto", "fast", "pettingzoo")


def make(
    name: str, num_envs: int, seed: int = 0, backend: str = "auto", **env_kwargs: Any
) -> VectorGame:
    """Build `num_envs` games of `name`; `env_kwargs` go to pettingzoo (e.g. go's board_size)."""
    from games.gym_env import CLASSIC_CONTROL, MINATAR_IDS, is_gym_id

    if is_gym_id(name):
        from games.gym_env import GymnasiumGame

        if backend not in ("auto", "gymnasium"):
            raise ValueError(f"game {name!r} has only the 'gymnasium' backend, got {backend!r}")
        return GymnasiumGame(name, num_envs, seed=seed, **env_kwargs)
    if name not in GAMES:
        known = (*GAMES, *CLASSIC_CONTROL, *MINATAR_IDS, "ALE/<Game>-v5")
        raise unknown_name_error("game", name, known)
    if backend not in BACKENDS:
        raise unknown_name_error("backend", backend, BACKENDS)
    chosen = GAMES[name][0] if backend == "auto" else backend
    if chosen not in GAMES[name]:
        raise ValueError(
            f"game {name!r} has no {chosen!r} backend; it has: {', '.join(GAMES[name])}"
        )
    if chosen == "fast":
        if env_kwargs:
            raise ValueError(f"the fast {name} backend takes no options, got {sorted(env_kwargs)}")
        if name == "tictactoe":
            from games.tictactoe import TicTacToe

            return TicTacToe(num_envs, seed=seed)
        from games.connect_four import ConnectFour

        return ConnectFour(num_envs, seed=seed)
    from games.pettingzoo_board import PettingZooBoardGame

    return PettingZooBoardGame(name, num_envs, seed=seed, **env_kwargs)


def observation_encoder(name: str, observation_shape: tuple[int, ...]) -> ObservationEncoder:
    """The encoder from `name`'s environment observations to network inputs of that shape."""
    if name not in GAMES:
        raise unknown_name_error("game", name, GAMES)
    if name == "tictactoe":
        from games.tictactoe import encode_observation
    elif name == "connect_four":
        from games.connect_four import encode_observation
    else:
        from games.pettingzoo_board import encode_observation
    return ObservationEncoder(observation_shape, encode_observation, name)
