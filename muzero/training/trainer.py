"""The learner side of a run: network, optimizer, replay buffer, checkpoints, evaluation, metrics.

The training loops of `muzero.training.run` drive a `Trainer`: they hand it finished games
(`add_games`), ask whether a step may run (`can_train`) and take it (`train_step`).
"""

from __future__ import annotations

import copy
import dataclasses
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch

import games
from muzero.checkpoint import checkpoint_config, latest_checkpoint, load_checkpoint, save_checkpoint
from muzero.config import RunConfig
from muzero.environment import build_network, make_game, make_search
from muzero.evaluation.matches import evaluate_both_seats, evaluate_episodes
from muzero.replay.buffer import ReplayBuffer, effective_sample_fraction
from muzero.replay.records import GameRecord
from muzero.replay.store import load_directory
from muzero.runtime import resolve_device
from muzero.training.learner import Learner, Reanalyse, sample_batch
from muzero.training.reporting import MetricsLog, Progress, WaitShares, format_waits
from muzero.training.rundir import RunPaths


def make_buffer(config: RunConfig, probe: games.VectorGame) -> ReplayBuffer:
    """An empty replay buffer shaped for the game, with its symmetries when it declares any."""
    symmetries = probe.symmetries() or None
    return ReplayBuffer(
        config.replay,
        probe.frame_shape,  # one frame per step
        probe.frame_dtype,
        probe.num_actions,
        config.game.discount,
        probe.num_players == 2,
        symmetries,
        stack_frames=config.game.stack_frames,
    )


def make_reanalyse(config: RunConfig, probe: games.VectorGame) -> Reanalyse | None:
    """The learner's reanalyse search (the actors' search settings), or None when
    `replay.reanalyse_fraction` is 0."""
    if config.replay.reanalyse_fraction == 0:
        return None
    return Reanalyse(
        config.search,
        config.game.discount,
        probe.num_players == 2,
        network=config.replay.reanalyse_network,
        add_noise=config.selfplay.add_noise,
        policy_target_smoothing=config.selfplay.policy_target_smoothing,
        seed=config.seed,
    )


def uses_target_network(config: RunConfig) -> bool:
    """Whether the learner keeps a target network theta^- (value bootstraps or reanalyse)."""
    replay = config.replay
    reanalyse_target = replay.reanalyse_fraction > 0 and replay.reanalyse_network == "target"
    return replay.value_bootstrap in ("target", "reanalyse") or reanalyse_target


def evaluation_game_config(config: RunConfig) -> RunConfig:
    """`config` with game.max_moves lowered to evaluation.max_moves, where that is set and lower."""
    cap, own = config.evaluation.max_moves, config.game.max_moves
    if cap == 0 or 0 < own <= cap:
        return config
    return dataclasses.replace(config, game=dataclasses.replace(config.game, max_moves=cap))


_EVALUATION_COUNTS = ("eval_opponent_games", "eval_episodes")


class Evaluation:
    """In-training evaluation of one network with greedy search: two-player games against
    `evaluation.opponent` in both seats, single-agent games by the returns of greedy episodes."""

    def __init__(self, config: RunConfig, network: torch.nn.Module, device: str):
        """Evaluate `network` (on `device`) with the weights it holds at each `run`."""
        self.config = config
        self.single_agent = games.spec(config.game.name).single_agent
        self.search = make_search(config, network, device)
        self._game: games.VectorGame | None = None

    def run(self, step: int, rng: np.random.Generator) -> dict[str, float]:
        """The evaluation metrics of the network's weights at training step `step`."""
        e = self.config.evaluation
        if not self.single_agent:
            result = evaluate_both_seats(
                self.search,
                self.config.game.name,
                e.opponent,
                e.games,
                seed=self.config.seed + step,
                num_simulations=e.num_simulations or None,
            )
            return {**{f"eval_{k}": v for k, v in result.items()}, "eval_opponent_games": e.games}
        if self._game is None:
            # At most 32 games in lockstep; more episodes run as those finish.
            self._game = make_game(
                evaluation_game_config(self.config),
                min(e.games, 32),
                seed=self.config.seed + 10_000,
                evaluation=True,
            )
        returns = evaluate_episodes(
            self.search, self._game, e.games, rng, e.num_simulations or None
        )
        return {
            "eval_mean_return": float(returns.mean()),
            "eval_std_return": float(returns.std()),
            "eval_min_return": float(returns.min()),
            "eval_max_return": float(returns.max()),
            "eval_episodes": e.games,
        }


class Trainer:
    """The learner side of a run: network, optimizer, buffer, checkpoints, metrics."""

    def __init__(self, config: RunConfig, paths: RunPaths, resume: bool):
        self.config = config
        self.paths = paths
        torch.manual_seed(config.seed)
        self.network, self.probe = build_network(config)
        self.device = resolve_device(config.training.device)
        self.network.to(self.device)
        self.learner = Learner(
            self.network, config.training, self.device, make_reanalyse(config, self.probe)
        )
        self.buffer = make_buffer(config, self.probe)
        self.rng = np.random.default_rng(config.seed)
        self.metrics = MetricsLog(paths)
        self.progress = Progress(
            config.training.log_interval_seconds, config.training.training_steps
        )
        self.losses: dict[str, float] = {}
        # Ticked by the asynchronous learner loop (`muzero.training.run.learn`); sync runs take
        # turns, so neither side waits and nothing is reported.
        self.waits = WaitShares()
        self.last_evaluation: dict[str, float] = {}
        self._evaluation: Evaluation | None = None
        self._averaged_network: torch.nn.Module | None = None
        self.games_seen = 0
        self.frames = 0  # emulator frames received: sampleable positions x the game's frame skip
        self.episode_returns: list[float] = []  # self-play returns since the last log line
        if resume:
            self._restore()

    def _restore(self) -> None:
        path = latest_checkpoint(self.paths.checkpoints)
        if path is not None:
            payload = load_checkpoint(path)
            self.network.load_state_dict(payload["model"])
            saved = checkpoint_config(payload).training.optimizer
            wanted = self.config.training.optimizer
            if saved != wanted:
                # Another optimizer's state does not load (torch raises ValueError or KeyError
                # by pair): the weights carry over, the optimizer starts afresh.
                print(
                    f"warning: {path}: optimizer state of training.optimizer = {saved!r} does "
                    f"not fit training.optimizer = {wanted!r}; starting it afresh",
                    file=sys.stderr,
                )
            elif payload.get("optimizer"):
                self.learner.optimizer.load_state_dict(payload["optimizer"])
            self.learner.step = int(payload["step"])
            if payload.get("target") and uses_target_network(self.config):
                self.learner.load_target_state(payload["target"])
            if self.learner.average is not None:
                if payload.get("average"):
                    self.learner.average.load_state_dict(payload["average"])
                else:  # averaging switched on at resume: it starts from the saved weights
                    self.learner.average.update(self.network)
        records, warnings = load_directory(self.paths.replay)
        for w in warnings:
            print(f"warning: {w}", file=sys.stderr)
        for record in records:
            self.buffer.add(record)
        self.games_seen = len(records)
        print(
            f"resumed {self.paths.root} at step {self.learner.step} with {len(records)} games "
            f"({len(self.buffer)} positions held)",
            file=sys.stderr,
        )

    def save(self) -> Path:
        """Write a checkpoint at the current step and point `latest` at it."""
        return save_checkpoint(
            self.paths.checkpoints,
            self.network,
            self.learner.optimizer,
            self.learner.step,
            self.config,
            self.probe.observation_shape,
            self.probe.num_actions,
            target=self.learner.target_state(),
            average=self.learner.average.state_dict() if self.learner.average else None,
        )

    def add_games(self, records: Sequence[GameRecord]) -> None:
        """Put finished games (or sequences of unfinished episodes) into the buffer."""
        for record in records:
            self.buffer.add(record)
            steps = record.length - record.context - record.lookahead
            self.frames += steps * self.probe.frames_per_step
            if np.isfinite(record.episode_return):
                self.episode_returns.append(record.episode_return)
        self.games_seen += len(records)

    def can_train(self) -> bool:
        """Enough data, steps left, and (with a ratio) not ahead of the data."""
        t = self.config.training
        if self.learner.step >= t.training_steps or len(self.buffer) == 0:
            return False
        if self.buffer.positions_added < t.min_replay_positions:
            return False
        if t.train_ratio > 0:
            allowed = t.train_ratio * (self.buffer.positions_added - t.min_replay_positions)
            return self.learner.step < max(allowed, 1)
        return True

    def evaluation_due(self) -> bool:
        """Whether this step evaluates: every `evaluation.interval_steps`, when games are set."""
        e = self.config.evaluation
        return e.games > 0 and self.learner.step % e.interval_steps == 0

    def maybe_evaluate(self) -> None:
        """Every `evaluation.interval_steps`, play the configured opponent in both seats."""
        if not self.evaluation_due():
            return
        network = self._evaluation_network()
        if self._evaluation is None:
            self._evaluation = Evaluation(self.config, network, self.device)
        self.record_evaluation(self.learner.step, self._evaluation.run(self.learner.step, self.rng))

    def record_evaluation(self, step: int, metrics: dict[str, float]) -> None:
        """Log what `Evaluation.run` returned for the weights of `step`; show it in progress."""
        self.last_evaluation = {k: v for k, v in metrics.items() if k not in _EVALUATION_COUNTS}
        self.metrics.log(step, metrics)

    def _evaluation_network(self) -> torch.nn.Module:
        """The network evaluation plays: the live one, or a copy holding the averaged weights."""
        average = self.learner.average
        if average is None:
            return self.network
        if self._averaged_network is None:
            self._averaged_network = copy.deepcopy(self.network)
        self._averaged_network.load_state_dict(average.state)
        return self._averaged_network

    def train_step(self) -> None:
        """Sample a batch, take one gradient step, checkpoint and log when due."""
        t = self.config.training
        batch = sample_batch(self.buffer, t, self.rng, self.learner.step)
        self.losses = self.learner.train_step(batch)
        if self.config.replay.prioritized:
            self.buffer.update_priorities(batch.index, self.learner.last_priority)
            # How much of the batch the importance weights leave (Design: prioritized replay).
            self.losses["replay_ess"] = effective_sample_fraction(batch.weight)
        if self.learner.step % t.checkpoint_interval == 0:
            self.save()
        self.maybe_evaluate()

    def maybe_log(self, extra: dict[str, float] | None = None, force: bool = False) -> None:
        """Print the progress line and append metrics when due."""
        if not (force or self.progress.due()):
            return
        ev = self.last_evaluation
        shown = ""
        if "eval_mean_return" in ev:
            shown = (
                f" | eval return {ev['eval_mean_return']:.1f} "
                f"(min {ev['eval_min_return']:.0f} max {ev['eval_max_return']:.0f})"
            )
        elif ev:
            shown = (
                f" | vs {self.config.evaluation.opponent}: score {ev['eval_score']:.2f} (W/D/L "
                f"first {ev['eval_first_wins']}/{ev['eval_first_draws']}/{ev['eval_first_losses']}"
                f", second {ev['eval_second_wins']}/{ev['eval_second_draws']}/"
                f"{ev['eval_second_losses']})"
            )
        returns = {}
        if self.probe.num_players == 1 and self.episode_returns:
            returns = {
                "selfplay_return": float(np.mean(self.episode_returns)),
                "selfplay_episodes": len(self.episode_returns),
            }
            shown = f" | self-play return {returns['selfplay_return']:.1f}{shown}"
            self.episode_returns = []
        if self.probe.num_players == 1:
            returns["frames"] = self.frames
        waits = self.waits.shares()
        rates = self.progress.report(
            self.learner.step,
            self.games_seen,
            self.buffer.positions_added,
            self.losses,
            format_waits(waits) + shown,
        )
        self.metrics.log(
            self.learner.step,
            {
                **self.losses,
                **rates,
                **waits,
                **(extra or {}),
                **returns,
                "games": self.games_seen,
                "positions": self.buffer.positions_added,
            },
        )

    def done(self) -> bool:
        """Whether the configured number of training steps has been reached."""
        return self.learner.step >= self.config.training.training_steps

    def close(self) -> None:
        """Final checkpoint and metrics."""
        self.save()
        self.maybe_log(force=True)
        self.metrics.close()
