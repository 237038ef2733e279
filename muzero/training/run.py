"""Training runs: start or resume one, synchronous (one process) or asynchronous (actor processes).

Actors and the learner meet only in the run directory (`muzero.training.rundir`): an actor reads
`checkpoints/latest` and writes games; the learner tails `replay/` and writes checkpoints.
`--sync` runs both in turns in one process and is reproducible from the seed.
"""

from __future__ import annotations

import contextlib
import signal
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import games
from muzero.checkpoint import latest_checkpoint
from muzero.config import RunConfig
from muzero.replay.store import DirectoryTailer
from muzero.runtime import configure_torch
from muzero.training.actors import (
    default_num_actors,
    start_actor,
    start_actor_processes,
    stop_actor_processes,
)
from muzero.training.rundir import (
    RunPaths,
    prepare_run,
    resume_run,
    stop_requested,
    write_learner_status,
)
from muzero.training.trainer import Trainer


@contextlib.contextmanager
def _sigterm_as_interrupt() -> Iterator[None]:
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


def train_sync(config: RunConfig, paths: RunPaths, resume: bool = False) -> Trainer:
    """Self-play and training in turns in one process; reproducible from `config.seed`."""
    configure_torch()
    trainer = Trainer(config, paths, resume)
    actor, writer = start_actor(
        config, trainer.network, paths, config.seed + 1, name=f"sync{trainer.learner.step}"
    )
    free_running = config.training.train_ratio <= 0
    trained_since_move = 0
    try:
        while not trainer.done() and not stop_requested(paths):
            # With a ratio the data decides; without one, one step per lockstep move.
            if trainer.can_train() and (not free_running or trained_since_move == 0):
                trainer.train_step()
                trained_since_move += 1
            else:
                actor.checkpoint_step = actor.training_step = trainer.learner.step
                records = actor.play_move()
                writer.write_many(records)
                trainer.add_games(records)
                trained_since_move = 0
            trainer.maybe_log()
    except KeyboardInterrupt:
        print("interrupted: writing a final checkpoint", file=sys.stderr)
    finally:
        writer.close()
        trainer.close()
    return trainer


def train_async(config: RunConfig, paths: RunPaths, resume: bool = False) -> Trainer:
    """The learner in this process, `selfplay.num_actors` actor processes beside it."""
    configure_torch()
    trainer = Trainer(config, paths, resume)
    if not resume or latest_checkpoint(paths.checkpoints) is None:
        trainer.save()  # actors start from the same initial weights as the learner
    tailer = DirectoryTailer(paths.replay)
    if resume:
        tailer.poll()  # the games already loaded by the trainer
    num_actors = config.selfplay.num_actors or default_num_actors()
    stop, actors = start_actor_processes(paths, num_actors)
    last_poll = 0.0
    try:
        while not trainer.done() and not stop_requested(paths):
            now = time.time()
            if now - last_poll > 0.2 or not trainer.can_train():
                trainer.add_games(tailer.poll())
                if now - last_poll > 0.2:
                    last_poll = now
                    write_learner_status(
                        paths, trainer.learner.step, trainer.buffer.positions_added,
                        trainer.games_seen,
                    )  # fmt: skip
                    if not any(p.is_alive() for p in actors):
                        raise RuntimeError("all actor processes died; see their errors above")
            if trainer.can_train():
                trainer.train_step()
            else:
                time.sleep(0.01)
            trainer.maybe_log()
    except KeyboardInterrupt:
        print("interrupted: stopping actors and writing a final checkpoint", file=sys.stderr)
    finally:
        stop_actor_processes(stop, actors)
        trainer.add_games(tailer.poll())
        trainer.close()
    return trainer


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
) -> Trainer:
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
