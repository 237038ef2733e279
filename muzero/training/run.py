"""Training runs: the run directory, synchronous and asynchronous (actor processes) training.

Run directory layout (everything the processes share):

    config.toml           the resolved config of the run
    replay/*.mcap[.tmp]   game segments written by the actors (MCAP)
    checkpoints/          checkpoint-<step>.pt and the `latest` pointer
    metrics.jsonl         one JSON object per log line
    tensorboard/          TensorBoard events (when tensorboard is installed)

Actors and the learner meet only there: an actor reads `checkpoints/latest` and writes games; the
learner tails `replay/` and writes checkpoints. `--sync` runs both in turns in one process and is
reproducible from the seed.
"""

from __future__ import annotations

import contextlib
import copy
import dataclasses
import json
import multiprocessing as mp
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path

import numpy as np
import torch

import games
from muzero import __version__
from muzero.checkpoint import (
    checkpoint_config,
    latest_checkpoint,
    load_checkpoint,
    save_checkpoint,
)
from muzero.config import ConfigError, RunConfig, load_config, to_toml
from muzero.environment import build_network, make_game
from muzero.evaluation.matches import evaluate_both_seats, evaluate_episodes
from muzero.networks import MuZeroNetwork
from muzero.networks.inference import NetworkSearch
from muzero.replay.buffer import ReplayBuffer, effective_sample_fraction
from muzero.replay.store import DirectoryTailer, GameWriter, load_directory
from muzero.runtime import configure_torch
from muzero.training.learner import Learner, sample_batch
from muzero.training.selfplay import SelfPlayActor


@dataclass
class RunPaths:
    """Where each part of a run lives."""

    root: Path

    @property
    def config(self) -> Path:
        return self.root / "config.toml"

    @property
    def replay(self) -> Path:
        return self.root / "replay"

    @property
    def checkpoints(self) -> Path:
        return self.root / "checkpoints"

    @property
    def metrics(self) -> Path:
        return self.root / "metrics.jsonl"

    @property
    def stop_file(self) -> Path:
        return self.root / "STOP"

    @property
    def learner_status(self) -> Path:
        return self.root / "learner.json"


def write_learner_status(paths: RunPaths, step: int, positions: int, games_seen: int) -> None:
    """Atomically publish the learner's progress, which actors read to keep the training ratio."""
    tmp = paths.learner_status.with_name(f"learner.json.tmp{os.getpid()}")
    tmp.write_text(
        json.dumps({"step": step, "positions": positions, "games": games_seen, "time": time.time()})
    )
    os.replace(tmp, paths.learner_status)


def read_learner_status(paths: RunPaths) -> dict | None:
    """The learner's last published progress, or None before it published any."""
    try:
        return json.loads(paths.learner_status.read_text())
    except (FileNotFoundError, json.JSONDecodeError):
        return None


def code_version() -> str:
    """The package version plus the git commit of the source tree, when there is one."""
    try:
        commit = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"],
            cwd=Path(__file__).parent,
            capture_output=True,
            text=True,
            timeout=5,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        commit = ""
    return f"{__version__}+{commit}" if commit else __version__


def default_run_dir(config: RunConfig) -> Path:
    """runs/<config name>-<date-time>."""
    return Path("runs") / f"{config.name}-{datetime.now():%Y%m%d-%H%M%S}"


class MetricsLog:
    """Appends metrics to metrics.jsonl and, when tensorboard is installed, to TensorBoard."""

    def __init__(self, paths: RunPaths):
        self.file = open(paths.metrics, "a")  # noqa: SIM115 - closed in close()
        self.writer = None
        try:
            from torch.utils.tensorboard import SummaryWriter

            self.writer = SummaryWriter(str(paths.root / "tensorboard"))
        except ImportError:
            pass

    def log(self, step: int, values: dict[str, float]) -> None:
        """Record one set of scalars at a training step."""
        self.file.write(json.dumps({"step": step, "time": time.time(), **values}) + "\n")
        self.file.flush()
        if self.writer is not None:
            for key, value in values.items():
                if isinstance(value, (int, float)):
                    self.writer.add_scalar(key, value, step)

    def close(self) -> None:
        """Flush and close both sinks."""
        self.file.close()
        if self.writer is not None:
            self.writer.close()


class Progress:
    """A live one-line progress report, printed at most every `interval` seconds."""

    def __init__(self, interval: float, total_steps: int, stream=sys.stderr):
        self.interval = interval
        self.total = total_steps
        self.stream = stream
        self.start = time.time()
        self.last = 0.0
        self.last_step = 0
        self.last_games = 0
        self.last_time = self.start

    def due(self) -> bool:
        """Whether a report is due."""
        return time.time() - self.last >= self.interval

    def report(
        self, step: int, games_seen: int, positions: int, losses: dict[str, float], extra: str = ""
    ) -> dict[str, float]:
        """Print one progress line; return the rates it computed."""
        now = time.time()
        dt = max(now - self.last_time, 1e-9)
        rates = {
            "steps_per_s": (step - self.last_step) / dt,
            "games_per_s": (games_seen - self.last_games) / dt,
            "elapsed_s": now - self.start,
        }
        if "loss" in losses:
            loss = (
                f"loss {losses['loss']:.4f} (v {losses.get('value_loss', 0):.3f} "
                f"r {losses.get('reward_loss', 0):.3f} p {losses.get('policy_loss', 0):.3f}"
            )
            if "consistency_loss" in losses:
                loss += f" c {losses['consistency_loss']:.3f}"
            if "termination_loss" in losses:
                loss += f" d {losses['termination_loss']:.3f}"
            loss += ")"
        else:
            loss = "loss - (waiting for data)"
        line = (
            f"[{now - self.start:7.1f}s] step {step}/{self.total} | games {games_seen} | "
            f"positions {positions} | {loss} | "
            f"{rates['steps_per_s']:.1f} steps/s {rates['games_per_s']:.1f} games/s{extra}"
        )
        print(line, file=self.stream, flush=True)
        self.last, self.last_time, self.last_step, self.last_games = now, now, step, games_seen
        return rates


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


def _store_metadata(config: RunConfig) -> dict[str, str]:
    return {"config": to_toml(config), "code_version": code_version(), "game": config.game.name}


def prepare_run(config: RunConfig, run_dir: Path | None) -> RunPaths:
    """Create a new run directory with its resolved config; refuse to overwrite an existing run."""
    paths = RunPaths(Path(run_dir) if run_dir else default_run_dir(config))
    if paths.config.exists():
        raise ConfigError(
            f"{paths.root}: already holds a run; use --resume {paths.root} to "
            "continue it, or choose another --run-dir"
        )
    for d in (paths.root, paths.replay, paths.checkpoints):
        d.mkdir(parents=True, exist_ok=True)
    paths.config.write_text(to_toml(config))
    return paths


def resume_run(run_dir: Path, overrides: list[str] = ()) -> tuple[RunConfig, RunPaths]:
    """Load the config of an existing run (with optional overrides, e.g. more training steps)."""
    paths = RunPaths(Path(run_dir))
    if not paths.config.exists():
        raise ConfigError(f"{paths.root}: not a run directory (no config.toml)")
    config = load_config(paths.config, overrides)
    return config, paths


def evaluation_game_config(config: RunConfig) -> RunConfig:
    """`config` with game.max_moves lowered to evaluation.max_moves, where that is set and lower."""
    cap, own = config.evaluation.max_moves, config.game.max_moves
    if cap == 0 or 0 < own <= cap:
        return config
    return dataclasses.replace(config, game=dataclasses.replace(config.game, max_moves=cap))


class TrainingSession:
    """The learner side of a run: network, optimizer, buffer, checkpoints, metrics."""

    def __init__(self, config: RunConfig, paths: RunPaths, resume: bool):
        self.config = config
        self.paths = paths
        torch.manual_seed(config.seed)
        self.network, self.probe = build_network(config)
        self.learner = Learner(self.network, config.training, config.device)
        self.buffer = make_buffer(config, self.probe)
        self.rng = np.random.default_rng(config.seed)
        self.metrics = MetricsLog(paths)
        self.progress = Progress(
            config.training.log_interval_seconds, config.training.training_steps
        )
        self.losses: dict[str, float] = {}
        self.last_evaluation: dict[str, float] = {}
        self._evaluation = None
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
            if payload.get("target") and self.config.replay.value_bootstrap == "target":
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

    def add_games(self, records) -> None:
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

    def maybe_evaluate(self) -> None:
        """Every `evaluation.interval_steps`, play the configured opponent in both seats."""
        e = self.config.evaluation
        if e.games <= 0 or self.learner.step % e.interval_steps != 0:
            return
        if self.probe.num_players == 1:
            self._evaluate_episodes()
            return
        network = self._evaluation_network()
        if self._evaluation is None:
            self._evaluation = NetworkSearch(
                network,
                self.config.search,
                self.config.game.discount,
                two_player=True,
                device=self.config.device,
            )
        result = evaluate_both_seats(
            self._evaluation,
            self.config.game.name,
            e.opponent,
            e.games,
            seed=self.config.seed + self.learner.step,
            num_simulations=e.num_simulations or None,
        )
        self.last_evaluation = {f"eval_{k}": v for k, v in result.items()}
        self.metrics.log(
            self.learner.step, {**self.last_evaluation, "eval_opponent_games": e.games}
        )

    def _evaluation_network(self) -> torch.nn.Module:
        """The network evaluation plays: the live one, or a copy holding the averaged weights."""
        average = self.learner.average
        if average is None:
            return self.network
        if self._averaged_network is None:
            self._averaged_network = copy.deepcopy(self.network)
        self._averaged_network.load_state_dict(average.state)
        return self._averaged_network

    def _evaluate_episodes(self) -> None:
        """Single-agent games: mean return of `evaluation.games` greedy episodes."""
        e = self.config.evaluation
        network = self._evaluation_network()
        if self._evaluation is None:
            # At most 32 games in lockstep; more episodes run as those finish.
            game = make_game(
                evaluation_game_config(self.config),
                min(e.games, 32),
                seed=self.config.seed + 10_000,
                evaluation=True,
            )
            search = NetworkSearch(
                network, self.config.search, self.config.game.discount, two_player=False,
                device=self.config.device,
            )  # fmt: skip
            self._evaluation = (game, None, search)
        game, _, search = self._evaluation
        returns = evaluate_episodes(search, game, e.games, self.rng, e.num_simulations or None)
        self.last_evaluation = {
            "eval_mean_return": float(returns.mean()),
            "eval_std_return": float(returns.std()),
            "eval_min_return": float(returns.min()),
            "eval_max_return": float(returns.max()),
        }
        self.metrics.log(self.learner.step, {**self.last_evaluation, "eval_episodes": e.games})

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
        rates = self.progress.report(
            self.learner.step, self.games_seen, self.buffer.positions_added, self.losses, shown
        )
        self.metrics.log(
            self.learner.step,
            {
                **self.losses,
                **rates,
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


@contextlib.contextmanager
def _sigterm_as_interrupt():
    """Within the block, SIGTERM (kill, a job scheduler) stops training as Ctrl-C does."""

    def interrupt(signum, frame):
        raise KeyboardInterrupt

    if threading.current_thread() is not threading.main_thread():
        yield  # signal handlers can only be set from the main thread
        return
    previous = signal.signal(signal.SIGTERM, interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def _stop_requested(paths: RunPaths) -> bool:
    return paths.stop_file.exists()


def _start_actor(
    config: RunConfig, network: MuZeroNetwork, paths: RunPaths, seed: int, name: str
) -> tuple[SelfPlayActor, GameWriter]:
    """A self-play actor over `network` and the segment writer it sends its games to."""
    game = make_game(config, config.selfplay.games_per_actor, seed=seed)
    two_player = game.num_players == 2
    search = NetworkSearch(network, config.search, config.game.discount, two_player, config.device)
    actor = SelfPlayActor(game, search, config, np.random.default_rng(seed), name=name)
    writer = GameWriter(
        paths.replay,
        actor.name,
        _store_metadata(config),
        games_per_segment=config.selfplay.games_per_segment,
        step_records=config.selfplay.step_records,
        images={"auto": None, "on": True, "off": False}[config.selfplay.images],
    )
    return actor, writer


def train_sync(config: RunConfig, paths: RunPaths, resume: bool = False) -> TrainingSession:
    """Self-play and training in turns in one process; reproducible from `config.seed`."""
    configure_torch()
    session = TrainingSession(config, paths, resume)
    actor, writer = _start_actor(
        config, session.network, paths, config.seed + 1, name=f"sync{session.learner.step}"
    )
    free_running = config.training.train_ratio <= 0
    trained_since_move = 0
    try:
        while not session.done() and not _stop_requested(paths):
            # With a ratio the data decides; without one, one step per lockstep move.
            if session.can_train() and (not free_running or trained_since_move == 0):
                session.train_step()
                trained_since_move += 1
            else:
                actor.checkpoint_step = actor.training_step = session.learner.step
                records = actor.play_move()
                writer.write_many(records)
                session.add_games(records)
                trained_since_move = 0
            session.maybe_log()
    except KeyboardInterrupt:
        print("interrupted: writing a final checkpoint", file=sys.stderr)
    finally:
        writer.close()
        session.close()
    return session


# ------------------------------------------------------------------------------------------------
# Asynchronous training: actor processes write games, the learner (this process) tails them.


_RATIO_SLACK_STEPS = 100


def actor_main(run_dir: str, index: int, stop: mp.Event) -> None:
    """An actor process: play games with the newest checkpoint and write them to the store."""
    configure_torch()
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the learner decides when to stop
    paths = RunPaths(Path(run_dir))
    config = load_config(paths.config)
    network, _ = build_network(config)
    seed = config.seed + 1000 * (index + 1) + int(time.time()) % 1000
    actor, writer = _start_actor(config, network, paths, seed, name=f"actor{index}-{os.getpid()}")
    loaded: Path | None = None
    last_poll = last_status = 0.0
    waiting = False
    t = config.training
    learner_pid = os.getppid()
    try:
        # A learner killed outright (SIGKILL, OOM) cannot set `stop`: leave once orphaned.
        while not stop.is_set() and os.getppid() == learner_pid:
            if time.time() - last_poll >= config.selfplay.checkpoint_poll_seconds:
                last_poll = time.time()
                path = latest_checkpoint(paths.checkpoints)
                if path is not None and path != loaded:
                    try:
                        payload = load_checkpoint(path)
                        network.load_state_dict(payload["model"])
                        actor.checkpoint_step = actor.training_step = int(payload["step"])
                        loaded = path
                    except Exception as e:  # a checkpoint replaced under us: try again later
                        print(f"actor {index}: could not load {path}: {e}", file=sys.stderr)
            # Keep training steps per new position near the ratio: pause while the learner
            # already holds data for `_RATIO_SLACK_STEPS` steps more than it has taken.
            if t.train_ratio > 0 and time.time() - last_status >= 0.1:
                last_status = time.time()
                status = read_learner_status(paths)
                waiting = status is not None and (
                    (status["positions"] - t.min_replay_positions) * t.train_ratio
                    > status["step"] + _RATIO_SLACK_STEPS
                )
            if waiting:
                time.sleep(0.02)
                continue
            writer.write_many(actor.play_move())
    finally:
        writer.close()


def default_num_actors() -> int:
    """One actor per core beside the learner, at least one."""
    return max(1, (os.cpu_count() or 2) - 1)


def train_async(config: RunConfig, paths: RunPaths, resume: bool = False) -> TrainingSession:
    """The learner in this process, `selfplay.num_actors` actor processes beside it."""
    configure_torch()
    session = TrainingSession(config, paths, resume)
    if not resume or latest_checkpoint(paths.checkpoints) is None:
        session.save()  # actors start from the same initial weights as the learner
    tailer = DirectoryTailer(paths.replay)
    if resume:
        tailer.poll()  # the games already loaded by the session
    num_actors = config.selfplay.num_actors or default_num_actors()
    ctx = mp.get_context("spawn")
    stop = ctx.Event()
    actors = [
        ctx.Process(target=actor_main, args=(str(paths.root), i, stop), daemon=True)
        for i in range(num_actors)
    ]
    for p in actors:
        p.start()
    last_poll = 0.0
    try:
        while not session.done() and not _stop_requested(paths):
            now = time.time()
            if now - last_poll > 0.2 or not session.can_train():
                session.add_games(tailer.poll())
                if now - last_poll > 0.2:
                    last_poll = now
                    write_learner_status(
                        paths, session.learner.step, session.buffer.positions_added,
                        session.games_seen,
                    )  # fmt: skip
                    if not any(p.is_alive() for p in actors):
                        raise RuntimeError("all actor processes died; see their errors above")
            if session.can_train():
                session.train_step()
            else:
                time.sleep(0.01)
            session.maybe_log()
    except KeyboardInterrupt:
        print("interrupted: stopping actors and writing a final checkpoint", file=sys.stderr)
    finally:
        stop.set()
        for p in actors:
            p.join(timeout=30)
            if p.is_alive():
                p.terminate()
        session.add_games(tailer.poll())
        session.close()
    return session


def config_warnings(config: RunConfig) -> list[str]:
    """Settings that load fine but are probably a mistake for the configured game."""
    warnings = []
    selfplay = config.selfplay
    single_agent = games.spec(config.game.name).single_agent
    if single_agent and not selfplay.temperature_schedule:
        warnings.append(
            f"selfplay.temperature_moves = {selfplay.temperature_moves} and no "
            f"selfplay.temperature_schedule: self-play on {config.game.name} acts greedily after "
            f"move {selfplay.temperature_moves} of every episode (a board-game rule); set "
            "selfplay.temperature_schedule = [[0, 1.0]] to sample every move (FIDELITY 3.13)"
        )
    if config.evaluation.max_moves and not single_agent:
        warnings.append(
            f"evaluation.max_moves = {config.evaluation.max_moves} cuts single-agent episodes "
            f"only; {config.game.name} is played against an opponent and ignores it"
        )
    return warnings


def run_training(
    config: RunConfig | None,
    run_dir: Path | None = None,
    sync: bool = False,
    resume: Path | None = None,
    overrides: list[str] = (),
) -> TrainingSession:
    """Entry point of `muzero train`: start or resume a run in either mode."""
    if resume is not None:
        config, paths = resume_run(resume, list(overrides))
        paths.stop_file.unlink(missing_ok=True)
    else:
        paths = prepare_run(config, run_dir)
    print(f"run directory: {paths.root}", file=sys.stderr)
    for warning in config_warnings(config):
        print(f"warning: {warning}", file=sys.stderr)
    train = train_sync if sync else train_async
    with _sigterm_as_interrupt():
        return train(config, paths, resume=resume is not None)
