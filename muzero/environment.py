"""The configured game: gymnasium options from `[game]`, frame stacks, the network's shapes, the
encoder from an environment's own observations to network inputs (for the agent API), and the
search over the configured model (`search.model`).

Shared by training, evaluation and the agent, so that all three build the game one way.
"""

from __future__ import annotations

from functools import partial
from typing import Any

import numpy as np

import games
from games.base import ObservationEncoder
from muzero.config import RunConfig
from muzero.networks import MuZeroNetwork
from muzero.networks.inference import NetworkSearch
from muzero.networks.rules import RulesSearch
from muzero.networks.stacking import FrameStack, History, input_scale


def game_options(config: RunConfig, evaluation: bool = False) -> dict:
    """The keyword options of a gymnasium game from `[game]` (none for board games)."""
    g = config.game
    if not games.spec(g.name).single_agent:
        return {}
    return {
        "max_moves": g.max_moves,
        "frame_skip": g.frame_skip,
        "sticky_action_prob": g.sticky_action_prob,
        "frame_size": g.frame_size,
        "grayscale": g.grayscale,
        "max_pool": g.max_pool,
        # The paper's evaluation starts with random no-ops; a life is an episode only in training.
        "noop_max": g.eval_noop_max if evaluation else 0,
        "life_loss_terminal": g.life_loss_terminal and not evaluation,
    }


def make_game(
    config: RunConfig, num_envs: int, seed: int, evaluation: bool = False
) -> games.VectorGame:
    """B copies of the configured game; observations are frame stacks when stack_frames > 1."""
    game = games.make(
        config.game.name, num_envs=num_envs, seed=seed, **game_options(config, evaluation)
    )
    if config.game.stack_frames > 1:
        return FrameStack(game, config.game.stack_frames)
    return game


def build_network(config: RunConfig) -> tuple[MuZeroNetwork, games.VectorGame]:
    """The network for the configured game, and one single-copy game to read its shapes from."""
    probe = make_game(config, num_envs=1, seed=config.seed)
    scale = input_scale(
        probe.frame_shape,
        probe.frame_dtype,
        config.game.stack_frames,
        probe.num_actions,
    )
    # Board games draw their actions at board resolution for a residual g (FIDELITY 1.7).
    planes = probe.action_planes()
    network = MuZeroNetwork(
        probe.observation_shape, probe.num_actions, config.network, scale, action_planes=planes
    )
    return network, probe


class HistoryEncoder(ObservationEncoder):
    """A gymnasium game's raw observations to network inputs: the game's own frame processing
    (e.g. the 96x96 resize), then, with `game.stack_frames` S > 1, the last S frames and actions."""

    def __init__(self, probe: Any, stack: int, game: str) -> None:
        """Read the frame processing and shapes from a one-copy `probe` of the game."""
        inner = probe.game if isinstance(probe, FrameStack) else probe
        slot = inner.slots[0]
        space = getattr(slot.env, "observation_space", None)
        raw_shape = getattr(space, "shape", None)
        super().__init__(tuple(probe.observation_shape), slot.process, game, raw_shape)
        self.frame_shape = tuple(inner.observation_shape)
        self.stack = stack
        self._dtype = inner.observation_dtype
        self._pending_action = 0
        self.reset()

    def reset(self) -> None:
        """A new episode: the history is empty again."""
        self._history = (
            History(1, self.stack, self.frame_shape, self._dtype) if self.stack > 1 else None
        )
        self._fresh = True

    def record_action(self, action: int) -> None:
        """The action played after the last observation; it goes beside the next frame."""
        self._pending_action = int(action)

    def encode(self, raw: np.ndarray) -> np.ndarray:
        """One environment observation (raw or already a frame) to the network input."""
        raw = np.asarray(raw)
        if self._history is None:
            return super().encode(raw)
        is_frame = raw.shape == self.frame_shape and not self.is_raw(raw)
        frame = raw if is_frame else np.asarray(self.encode_fn(raw))
        if frame.shape != self.frame_shape:
            raise ValueError(
                f"{self.game}: an observation of shape {raw.shape} is neither the environment's "
                f"nor a frame {self.frame_shape}"
            )
        action = np.array([0 if self._fresh else self._pending_action])
        self._history.push(np.ones(1, bool), frame[None], action, fresh=self._fresh)
        self._fresh = False
        return self._history.stacked()[0]


def observation_encoder(config: RunConfig, probe: Any) -> ObservationEncoder:
    """The encoder for `config`'s game; `probe` is a one-copy game from `make_game`."""
    if games.spec(config.game.name).single_agent:
        return HistoryEncoder(probe, config.game.stack_frames, config.game.name)
    return games.observation_encoder(config.game.name, tuple(probe.observation_shape))


def make_search(config: RunConfig, network: MuZeroNetwork, device: str = "cpu") -> NetworkSearch:
    """The search self-play, evaluation and the agent run with `network`: over the learned model
    g, or with `search.model = "rules"` over the game's own rules (AlphaZero)."""
    game = games.spec(config.game.name)
    two_player = game.num_players == 2
    if config.search.model == "learned":
        return NetworkSearch(network, config.search, config.game.discount, two_player, device)
    if not game.rules_model:
        raise ValueError(
            f"search.model = 'rules': {config.game.name} has no rules model; the games with one: "
            + ", ".join(n for n, s in games.BOARD_GAMES.items() if s.rules_model)
        )
    rules = partial(make_game, config, seed=config.seed)
    return RulesSearch(network, config.search, config.game.discount, two_player, rules, device)
