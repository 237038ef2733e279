"""Typed records that travel between self-play, the replay store and the learner."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# dtype each per-step array must have; observations may be any fixed-size numeric or bool dtype.
STEP_DTYPES: dict[str, np.dtype] = {
    "actions": np.dtype(np.int64),
    "rewards": np.dtype(np.float32),
    "to_play": np.dtype(np.int8),
    "legal_masks": np.dtype(np.bool_),
    "root_values": np.dtype(np.float32),
    "policy_targets": np.dtype(np.float32),
}

# Every per-step array, in the order the store writes them.
ARRAY_FIELDS: tuple[str, ...] = ("observations", *STEP_DTYPES)

# Per-step arrays a record may lack (None): older files and hand-made records do not have them.
OPTIONAL_STEP_DTYPES: dict[str, np.dtype] = {
    "network_values": np.dtype(np.float32),
}


@dataclass(eq=False)  # field-wise == on arrays is ambiguous, so identity equality is kept
class GameRecord:
    """One finished (or cut) game/episode as arrays; T = number of steps taken."""

    observations: np.ndarray  # [T, *obs_shape]; the observation before each action, one frame
    actions: np.ndarray  # [T] int64
    rewards: np.ndarray  # [T] float32, reward the mover received right after its action
    to_play: np.ndarray  # [T] int8, player to move at each step (0 for single-player games)
    legal_masks: np.ndarray  # [T, A] bool
    root_values: np.ndarray  # [T] float32 search value at each step (from the mover's side)
    policy_targets: np.ndarray  # [T, A] float32 search policy target
    game_id: str = ""  # unique, e.g. f"{actor}-{seq}-{index}"
    game: str = ""  # game name, e.g. "tictactoe"
    seed: int = 0
    checkpoint_step: int = 0  # learner step of the network that played it
    terminated: bool = True  # False: cut (truncated); value bootstraps continue past the end
    created: float = 0.0  # unix time when finished
    # A sequence cut from an unfinished episode (FIDELITY 4.12): the first `context` steps are
    # only history for frame stacks and the last `lookahead` steps only feed the targets of the
    # steps before them; the buffer samples positions [context, T - lookahead). Whole games: 0, 0.
    context: int = 0
    lookahead: int = 0
    episode_start: int = 0  # the episode step of this record's step 0
    # Undiscounted return of the whole episode, on the record that ends it (NaN on the others
    # and in older files): sequences make `outcome` a partial sum.
    episode_return: float = float("nan")
    # [T] bool or None: the move at t was a uniformly random exploration move
    # (selfplay.random_move_probability) that differs from the search's; n-step value targets
    # stop there, so values are learned for the search's play, not for the random moves.
    explored: np.ndarray | None = None
    # [T] float32 or None: f's value of the root before the search (from the mover's side), the
    # bootstrap of `replay.value_bootstrap = "network"` (FIDELITY G9).
    network_values: np.ndarray | None = None

    @property
    def length(self) -> int:
        """Number of steps T."""
        return int(self.actions.shape[0])

    @property
    def num_actions(self) -> int:
        """Size A of the action space."""
        return int(self.legal_masks.shape[1])

    @property
    def num_players(self) -> int:
        """1 for single-agent games, else 1 + the highest player index that moved."""
        return 1 + int(self.to_play.max()) if self.length else 1

    @property
    def outcome(self) -> float:
        """Two-player: the final reward seen from player 0; one-player: the return.

        A two-player game is zero-sum here: the last mover's reward is negated when the last mover
        was player 1. A game where only player 0 moved (T=1) gives the same value both ways.
        """
        if self.length == 0:
            return 0.0
        if self.num_players == 1:
            return float(np.sum(self.rewards, dtype=np.float64))
        last = float(self.rewards[-1])
        return last if int(self.to_play[-1]) == 0 else -last

    def validate(self) -> None:
        """Check that shapes and dtypes agree; raise ValueError naming what is wrong."""
        where = f"game {self.game_id!r}" if self.game_id else "game record"
        for name in ARRAY_FIELDS:
            value = getattr(self, name)
            if not isinstance(value, np.ndarray):
                kind = type(value).__name__
                raise ValueError(f"{where}: {name} must be a numpy array, got {kind}")
        for name, dtype in STEP_DTYPES.items():
            value = getattr(self, name)
            if value.dtype != dtype:
                raise ValueError(f"{where}: {name} has dtype {value.dtype}, expected {dtype}")
        obs = self.observations
        if obs.dtype.kind not in "biuf" or obs.dtype.hasobject:
            raise ValueError(f"{where}: observations have unsupported dtype {obs.dtype}")
        if obs.ndim < 1:
            raise ValueError(f"{where}: observations must have a leading step axis")
        for name in ("actions", "rewards", "to_play", "root_values"):
            if getattr(self, name).ndim != 1:
                raise ValueError(
                    f"{where}: {name} must be 1-D [T], got shape {getattr(self, name).shape}"
                )
        for name in ("legal_masks", "policy_targets"):
            if getattr(self, name).ndim != 2:
                raise ValueError(
                    f"{where}: {name} must be 2-D [T, A], got shape {getattr(self, name).shape}"
                )
        steps = self.actions.shape[0]
        for name in ARRAY_FIELDS:
            if getattr(self, name).shape[0] != steps:
                raise ValueError(
                    f"{where}: {name} has {getattr(self, name).shape[0]} steps, actions has {steps}"
                )
        if self.legal_masks.shape[1] != self.policy_targets.shape[1]:
            raise ValueError(
                f"{where}: legal_masks has {self.legal_masks.shape[1]} actions, "
                f"policy_targets has {self.policy_targets.shape[1]}"
            )
        # explored goes in the /game summary, the others as /arrays; all are [T] or None.
        for name, dtype in {"explored": np.dtype(np.bool_), **OPTIONAL_STEP_DTYPES}.items():
            value = getattr(self, name)
            if value is not None and (
                not isinstance(value, np.ndarray) or value.dtype != dtype or value.shape != (steps,)
            ):
                raise ValueError(f"{where}: {name} must be a {dtype} array of shape ({steps},)")
        num_actions = self.legal_masks.shape[1]
        if steps and (self.actions.min() < 0 or self.actions.max() >= num_actions):
            raise ValueError(f"{where}: actions outside [0, {num_actions})")
        if steps and self.to_play.min() < 0:
            raise ValueError(f"{where}: to_play has a negative player index")
        if self.context < 0 or self.lookahead < 0 or self.context + self.lookahead > steps:
            raise ValueError(
                f"{where}: context {self.context} + lookahead {self.lookahead} exceed {steps} steps"
            )
        for name, kind in (("game_id", str), ("game", str)):
            if not isinstance(getattr(self, name), kind):
                raise ValueError(f"{where}: {name} must be a str")
