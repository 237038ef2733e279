"""The game registry: each game's name, players, backends, observation encoding, how to show its
boards and moves, and the opponents it can be played against.

Callers ask the registry (`spec(name)`, `lookup(name)`) instead of testing a game's name, so a new
game is one adapter module plus one `GameSpec` here, or, from outside the package, one
`register(GameSpec(...))` call (docs/extending.md). Board games are listed by name; every
gymnasium id that `games.gym_env` adapts (classic control, MinAtar, ALE) shares one single-agent
spec. Modules behind a spec are imported only when a field is used, so reading the registry does
not import pettingzoo, OpenSpiel or gymnasium.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

import numpy as np

from games.base import unknown_name_error

if TYPE_CHECKING:
    from games.opponents import Opponent

OpponentFactory = Callable[[str, int], "Opponent"]  # (argument after the colon, seed) -> Opponent


def _lazy(path: str) -> Callable[..., Any]:
    """A callable that imports `module:attribute` on its first call."""
    module, _, attribute = path.partition(":")

    def call(*args: Any, **kwargs: Any) -> Any:
        return getattr(importlib.import_module(module), attribute)(*args, **kwargs)

    call.__qualname__ = call.__name__ = attribute
    return call


@dataclass(frozen=True)
class GameSpec:
    """What the rest of the code may know about one game (or one family of gymnasium ids)."""

    name: str
    num_players: int
    # The backends `games.make` can build, the first being what "auto" picks.
    backends: tuple[str, ...]
    # The numpy kernel of the "fast" backend: (num_envs, seed=...) -> VectorGame.
    kernel: Callable[..., Any] | None = None
    # The encoder from the environment's own observation to the network input; None: as is.
    encode_observation: Callable[[np.ndarray], np.ndarray] | None = None
    # Names of the two sides where the game's boards mark them ("x", "o"); None: "p0", "p1".
    player_marks: tuple[str, str] | None = None
    # Whether a recorded game can be replayed move by move in the game's own kernel (the log
    # viewer's boards and `muzero play`).
    replays_moves: bool = False
    # How a person names each legal move ([A] bool mask -> text); None: the action ids.
    move_help: Callable[[np.ndarray], str] | None = None
    # Opponent name -> factory; "random" is every board game's.
    opponents: Mapping[str, OpponentFactory] = field(default_factory=dict)
    # Whether the kernel copies and restores positions (VectorGame.get_state / set_state), so
    # that a search can play the game's true rules (search.model = "rules", AlphaZero).
    rules_model: bool = False

    @property
    def single_agent(self) -> bool:
        """One player with rewards from the environment (gymnasium games)."""
        return self.num_players == 1

    def make_opponent(self, text: str, seed: int = 0) -> Opponent:
        """The opponent named `text` (`name` or `name:ARG`), e.g. `mcts:1000`."""
        name, _, arg = text.partition(":")
        factory = self.opponents.get(name)
        if factory is not None:
            try:
                return factory(arg, seed)
            except ValueError:
                pass
        raise ValueError(
            f"unknown opponent {text!r} for {self.name}; known: {self.opponent_help()}"
        )

    def opponent_help(self) -> str:
        """The opponents of this game as a user types them."""
        return ", ".join(_OPPONENT_FORMS.get(n, n) for n in self.opponents) or "none"


_OPPONENT_FORMS = {"alphabeta": "alphabeta:DEPTH", "mcts": "mcts:SIMS"}


def _no_argument(make: Callable[[int], Opponent]) -> OpponentFactory:
    def factory(arg: str, seed: int) -> Opponent:
        if arg:
            raise ValueError(f"takes no argument, got {arg!r}")
        return make(seed)

    return factory


def _random(seed: int) -> Opponent:
    from games.opponents import RandomOpponent

    return RandomOpponent(seed)


def _perfect_tictactoe(seed: int) -> Opponent:
    from games.opponents import PerfectTicTacToe

    return PerfectTicTacToe(seed)


def _alphabeta(arg: str, seed: int) -> Opponent:
    from games.opponents import AlphaBetaConnectFour

    return AlphaBetaConnectFour(int(arg or 4), seed)


def _mcts(game: str) -> OpponentFactory:
    def factory(arg: str, seed: int) -> Opponent:
        from games.opponents import MCTSBot

        return MCTSBot(game, int(arg or 1000), seed)

    return factory


def tictactoe_move_help(legal: np.ndarray) -> str:
    """The free squares drawn in place: action a is display row a % 3, column a // 3."""
    rows = [
        " ".join(str(3 * c + r) if legal[3 * c + r] else "." for c in range(3)) for r in range(3)
    ]
    return "legal moves (the number of each free square):\n" + "\n".join(rows)


def column_move_help(legal: np.ndarray) -> str:
    """The legal columns of a game where a move drops a stone into a column."""
    return "legal moves (columns): " + " ".join(str(m) for m in np.flatnonzero(legal))


def action_id_help(legal: np.ndarray, shown: int = 40) -> str:
    """The legal action ids, the first `shown` of them."""
    moves = np.flatnonzero(legal)
    text = " ".join(str(m) for m in moves[:shown])
    more = f" ... ({moves.size} in all)" if moves.size > shown else ""
    return f"legal moves (action ids): {text}{more}"


# The uniformly random opponent, which takes no argument: every board game's "random".
random_opponent: OpponentFactory = _no_argument(_random)
_RANDOM = {"random": random_opponent}

# The built-in board games, and those that `register` adds.
_BOARD_GAMES: dict[str, GameSpec] = {
    "tictactoe": GameSpec(
        "tictactoe",
        num_players=2,
        backends=("fast", "pettingzoo"),
        kernel=_lazy("games.tictactoe:TicTacToe"),
        encode_observation=_lazy("games.tictactoe:encode_observation"),
        player_marks=("x", "o"),
        replays_moves=True,
        move_help=tictactoe_move_help,
        opponents={
            **_RANDOM,
            "perfect": _no_argument(_perfect_tictactoe),
            "mcts": _mcts("tictactoe"),
        },
        rules_model=True,
    ),
    "connect_four": GameSpec(
        "connect_four",
        num_players=2,
        backends=("fast", "pettingzoo"),
        kernel=_lazy("games.connect_four:ConnectFour"),
        encode_observation=_lazy("games.connect_four:encode_observation"),
        player_marks=("x", "o"),
        replays_moves=True,
        move_help=column_move_help,
        opponents={**_RANDOM, "alphabeta": _alphabeta, "mcts": _mcts("connect_four")},
        rules_model=True,
    ),
    "go": GameSpec(
        "go",
        num_players=2,
        backends=("pettingzoo",),
        encode_observation=_lazy("games.pettingzoo_board:encode_observation"),
        opponents=_RANDOM,
    ),
    "chess": GameSpec(
        "chess",
        num_players=2,
        backends=("pettingzoo",),
        encode_observation=_lazy("games.pettingzoo_board:encode_observation"),
        opponents=_RANDOM,
    ),
}
BOARD_GAMES: Mapping[str, GameSpec] = MappingProxyType(_BOARD_GAMES)

# Every gymnasium id: one player, observations encoded by the adapter's own frame processing.
GYMNASIUM = GameSpec("gymnasium", num_players=1, backends=("gymnasium",))


def register(spec: GameSpec) -> None:
    """Add a two-player game built by its numpy kernel; a name already taken raises ValueError."""
    if lookup(spec.name) is not None:
        raise ValueError(f"a game named {spec.name!r} is already registered")
    if spec.num_players != 2:
        raise ValueError(
            f"{spec.name}: register() takes two-player games, got num_players = "
            f"{spec.num_players} (single-agent games are the gymnasium ids)"
        )
    if "fast" not in spec.backends or spec.kernel is None:
        raise ValueError(
            f"{spec.name}: a registered game is built by its numpy kernel: give "
            "backends=('fast',) and kernel=(num_envs, seed=...) -> VectorGame"
        )
    _BOARD_GAMES[spec.name] = spec


def lookup(name: str) -> GameSpec | None:
    """The spec of game `name`, or None where the registry does not know it (by its form)."""
    if name in BOARD_GAMES:
        return BOARD_GAMES[name]
    from games.gym_env import is_gym_id

    return GYMNASIUM if is_gym_id(name) else None


def spec(name: str) -> GameSpec:
    """The spec of game `name`; an unknown name raises ValueError listing the known ones."""
    found = lookup(name)
    if found is None:
        raise unknown_name_error("game", name, known_names())
    return found


def known_names() -> Sequence[str]:
    """Every name a user may give: the board games and the gymnasium ids (ALE as a pattern)."""
    from games.gym_env import CLASSIC_CONTROL, MINATAR_IDS

    return (*BOARD_GAMES, *CLASSIC_CONTROL, *MINATAR_IDS, "ALE/<Game>-v5")
