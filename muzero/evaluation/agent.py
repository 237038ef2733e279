"""The public agent API: a trained checkpoint that acts on what an environment hands out.

    agent = muzero.load_agent("runs/tictactoe/checkpoints", num_simulations=50)
    env.reset()
    observation, _, done, _, _ = env.last()
    action = agent.act(observation["observation"], observation["action_mask"])

`observation` is the environment's own observation (pettingzoo's `observation` entry, or what a
gymnasium env returns); the agent turns it into the network's input with the game's
`ObservationEncoder`, which also keeps any history a game needs (frame stacks) until `reset()`.
Evaluation, `muzero play` and the replay viewer all go through this class.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

import games
from muzero.checkpoint import (
    CheckpointError,
    checkpoint_config,
    evaluation_state,
    load_checkpoint,
)
from muzero.config import ConfigError, RunConfig, SearchConfig, from_dict, to_dict
from muzero.environment import build_network, make_game, make_search, observation_encoder
from muzero.networks import MuZeroNetwork


@dataclass
class Analysis:
    """What the search saw and thought at one position; arrays are over the A actions."""

    action: int  # the action the agent plays (greedy unless sampling was asked for)
    visit_counts: np.ndarray  # [A] int32 root visits
    policy: np.ndarray  # [A] float32, the search's policy (visit shares or Gumbel target)
    root_value: float  # the search's value for the player to move
    q_values: np.ndarray  # [A] float32, r + discount * V(child) seen from the mover; 0 if unvisited
    prior: np.ndarray  # [A] float32, the network's policy over legal actions
    network_value: float  # f's value at the root before any search

    def top_moves(self, n: int = 3) -> list[tuple[int, float, float]]:
        """Up to n actions with the largest policy share, as (action, share, Q value)."""
        order = np.lexsort((np.arange(len(self.policy)), -self.policy))[:n]
        return [
            (int(a), float(self.policy[a]), float(self.q_values[a]))
            for a in order
            if self.policy[a] > 0
        ]


def _check_overrides(search: SearchConfig, overrides: dict[str, Any]) -> SearchConfig:
    names = {f.name for f in dataclasses.fields(SearchConfig)}
    unknown = sorted(set(overrides) - names)
    if unknown:
        raise ConfigError(
            f"unknown search setting(s) {', '.join(unknown)}; known: {', '.join(sorted(names))}"
        )
    merged = {**to_dict(search), **overrides}
    # Only the search section is checked: the defaults of the other sections are not the run's.
    return from_dict({"search": merged}, "search overrides", complete=False).search


class Agent:
    """A network and its search, acting greedily on one position at a time (or on a batch)."""

    def __init__(
        self,
        network: MuZeroNetwork,
        config: RunConfig,
        probe: games.VectorGame | None = None,
        step: int = 0,
        path: str | None = None,
        seed: int = 0,
        averaged: bool = False,
    ) -> None:
        """Wrap a network; `config` gives the game, discount and search settings, `probe` (a
        one-copy game from `make_game`, built when not given) the shapes and the encoder."""
        probe = probe if probe is not None else make_game(config, 1, seed=config.seed)
        self.network = network.eval()
        self.config = config
        self.game = config.game.name
        self.observation_shape = tuple(probe.observation_shape)
        self.num_actions = int(probe.num_actions)
        self.step = int(step)
        self.path = path
        self.two_player = probe.num_players == 2
        self.averaged = averaged  # whether the weights are the run's average (training.ema_decay)
        self.search = make_search(config, network, config.device)
        self.encoder = observation_encoder(config, probe)
        self.rng = np.random.default_rng(seed)

    @property
    def name(self) -> str:
        """A short label: the checkpoint file name, or `agent` for an in-memory network."""
        return Path(self.path).name if self.path else "agent"

    def reset(self) -> None:
        """Start a new episode: forget any observation history."""
        self.encoder.reset()

    def _prepare(self, observation: Any, legal_mask: Any | None) -> tuple[np.ndarray, np.ndarray]:
        obs = self.encoder.encode(np.asarray(observation))
        if legal_mask is None:
            legal = np.ones(self.num_actions, dtype=bool)
        else:
            legal = np.asarray(legal_mask).astype(bool).reshape(-1)
            if legal.shape != (self.num_actions,):
                raise ValueError(
                    f"legal_mask must have {self.num_actions} entries for {self.game}, "
                    f"got shape {np.shape(legal_mask)}"
                )
            if not legal.any():
                raise ValueError("legal_mask has no legal action: the episode is over")
        return obs, legal

    def analyse(
        self,
        observation: Any,
        legal_mask: Any | None = None,
        to_play: int | None = None,
        num_simulations: int | None = None,
    ) -> Analysis:
        """Search from one environment observation; `to_play` is implied by the observation."""
        del to_play  # observations are already seen from the side to move
        obs, legal = self._prepare(observation, legal_mask)
        out = self.analyse_batch(obs[None], legal[None], num_simulations)[0]
        return out

    def act(
        self,
        observation: Any,
        legal_mask: Any | None = None,
        to_play: int | None = None,
    ) -> int:
        """The action the search picks (greedy, no exploration noise)."""
        action = self.analyse(observation, legal_mask, to_play).action
        self.encoder.record_action(action)
        return action

    @torch.inference_mode()
    def analyse_batch(
        self,
        observation: np.ndarray,
        legal_mask: np.ndarray,
        num_simulations: int | None = None,
    ) -> list[Analysis]:
        """Search from encoded observations [B, *observation_shape] with legal masks [B, A]."""
        if tuple(observation.shape[1:]) != self.observation_shape:
            raise ValueError(
                f"observation shape {tuple(observation.shape[1:])} does not match the network's "
                f"{self.observation_shape}"
            )
        # One h+f call gives both the prior shown and the search's root.
        root, hidden = self.search.root_inference(observation)
        result = self.search.search_from_root(
            root,
            hidden,
            legal_mask,
            self.rng,
            temperature=0.0,
            add_noise=False,
            num_simulations=num_simulations,
        )
        logits = np.where(legal_mask, root.prior_logits, -np.inf)
        prior = np.exp(logits - logits.max(1, keepdims=True))
        prior /= prior.sum(1, keepdims=True)
        policy = result.policy_target / np.maximum(
            result.policy_target.sum(1, keepdims=True), 1e-12
        )
        return [
            Analysis(
                action=int(result.action[b]),
                visit_counts=result.visit_counts[b],
                policy=policy[b].astype(np.float32),
                root_value=float(result.root_value[b]),
                q_values=result.q_values[b],
                prior=prior[b].astype(np.float32),
                network_value=float(root.value[b]),
            )
            for b in range(len(observation))
        ]


def agent_from_payload(
    payload: dict[str, Any],
    game: str | None = None,
    seed: int = 0,
    averaged: bool = True,
    **search_overrides: Any,
) -> Agent:
    """Build an Agent from a loaded checkpoint payload (see `load_agent`)."""
    path = payload.get("path")
    config = checkpoint_config(payload)
    if game is not None and config.game.name != game:
        raise CheckpointError(
            f"{path}: a checkpoint of {config.game.name!r}, but {game!r} was asked for"
        )
    if search_overrides:
        config = dataclasses.replace(
            config, search=_check_overrides(config.search, search_overrides)
        )
    obs_shape = tuple(int(x) for x in payload["observation_shape"])
    num_actions = int(payload["num_actions"])
    try:
        # As training built it (input scaling for frames included), so the weights mean the same.
        network, probe = build_network(config)
    except (ValueError, RuntimeError) as e:
        raise CheckpointError(f"{path}: its network config cannot be built ({e})") from None
    if tuple(probe.observation_shape) != obs_shape or probe.num_actions != num_actions:
        raise CheckpointError(
            f"{path}: saved for observations {list(obs_shape)} and {num_actions} actions, but its "
            f"config builds {list(probe.observation_shape)} and {probe.num_actions}"
        )
    weights = evaluation_state(payload, averaged)
    missing, unexpected, mismatched = _state_dict_diff(network, weights)
    if missing or unexpected or mismatched:
        parts = []
        if mismatched:
            parts.append("shape mismatch in " + ", ".join(mismatched[:3]))
        if missing:
            parts.append("missing " + ", ".join(missing[:3]))
        if unexpected:
            parts.append("unexpected " + ", ".join(unexpected[:3]))
        raise CheckpointError(
            f"{path}: its weights do not fit the network its config describes "
            f"({config.network.backbone}): {'; '.join(parts)}"
        )
    network.load_state_dict(weights)
    return Agent(
        network, config, probe, payload.get("step", 0), path, seed, weights is not payload["model"]
    )


def _state_dict_diff(
    network: torch.nn.Module, state: dict[str, torch.Tensor]
) -> tuple[list[str], list[str], list[str]]:
    """Missing keys, unexpected keys, and keys whose shapes differ (with the two shapes)."""
    own = network.state_dict()
    missing = [k for k in own if k not in state]
    unexpected = [k for k in state if k not in own]
    mismatched = [
        f"{k} {tuple(state[k].shape)} vs {tuple(own[k].shape)}"
        for k in own
        if k in state and tuple(state[k].shape) != tuple(own[k].shape)
    ]
    return missing, unexpected, mismatched


def load_agent(
    checkpoint_path: str | Path,
    game: str | None = None,
    seed: int = 0,
    averaged: bool = True,
    **search_overrides: Any,
) -> Agent:
    """Load a checkpoint file (or a run / checkpoints directory: its latest) as an Agent.

    `search_overrides` replace fields of the checkpoint's search config, e.g.
    `num_simulations=200`. `game`, when given, must match the checkpoint's game. The agent plays
    the averaged weights where the run kept them (`training.ema_decay`), unless `averaged` is
    False: then the live weights self-play used. A damaged file, a newer format, another game or
    weights of another network shape raise CheckpointError.
    """
    return agent_from_payload(
        load_checkpoint(checkpoint_path), game, seed, averaged, **search_overrides
    )
