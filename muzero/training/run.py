"""Training runs: start or resume one, synchronous (one process), asynchronous (actor processes),
or on a Ray cluster.

Local actors and the learner meet only in the run directory (`muzero.training.rundir`): an actor
reads `checkpoints/latest` and writes games; the learner tails `replay/` and writes checkpoints.
`--sync` runs both in turns in one process and is reproducible from the seed. `--backend ray`
runs them as Ray actors (muzero/distributed/ray_backend.py), imported only then.
"""

from __future__ import annotations

import contextlib
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Protocol

import games
from muzero.checkpoint import latest_checkpoint
from muzero.config import ConfigError, RunConfig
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

if TYPE_CHECKING:
    from muzero.distributed.ray_backend import RayRun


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


class Fleet(Protocol):
    """The self-play side of an asynchronous run, as the learner's loop sees it."""

    def check(self) -> None:
        """Called every 0.2 s: raise when self-play can no longer go on."""

    def new_weights(self, step: int) -> None:
        """The learner saved the checkpoint of `step`: self-play should play with it."""

    def stop(self) -> None:
        """End self-play; every game handed over by then is in the store."""


class ActorProcesses:
    """The local backend's fleet: actor processes that load the newest checkpoint file themselves
    and write their own segments (`muzero.training.actors.actor_main`)."""

    def __init__(self, paths: RunPaths, num_actors: int):
        """Start `num_actors` actor processes on the run."""
        self.stop_event, self.processes = start_actor_processes(paths, num_actors)

    def check(self) -> None:
        """Raise once every actor process has died."""
        if not any(p.is_alive() for p in self.processes):
            raise RuntimeError("all actor processes died; see their errors above")

    def new_weights(self, step: int) -> None:
        """Nothing to send: the actors poll `checkpoints/latest`."""

    def stop(self) -> None:
        """Let the actors finish their segments and leave."""
        stop_actor_processes(self.stop_event, self.processes)


def start_learner(
    config: RunConfig, paths: RunPaths, resume: bool, trainer_class: type[Trainer] = Trainer
) -> tuple[Trainer, DirectoryTailer]:
    """The trainer of an asynchronous run, its first checkpoint, and the tailer of its store."""
    configure_torch()
    trainer = trainer_class(config, paths, resume)
    if not resume or latest_checkpoint(paths.checkpoints) is None:
        trainer.save()  # actors start from the same initial weights as the learner
    tailer = DirectoryTailer(paths.replay)
    if resume:
        tailer.poll()  # the games already loaded by the trainer
    return trainer, tailer


def learn(
    trainer: Trainer,
    tailer: DirectoryTailer,
    fleet: Fleet,
    stopped: Callable[[], bool] = lambda: False,
) -> None:
    """The asynchronous learner: take the games in the store, train, publish progress, until the
    last step, a STOP file or `stopped()`."""
    paths = trainer.paths
    interval = trainer.config.training.checkpoint_interval
    last_poll = 0.0
    while not trainer.done() and not stop_requested(paths) and not stopped():
        now = time.time()
        if now - last_poll > 0.2 or not trainer.can_train():
            trainer.add_games(tailer.poll())
            if now - last_poll > 0.2:
                last_poll = now
                write_learner_status(
                    paths, trainer.learner.step, trainer.buffer.positions_added,
                    trainer.games_seen,
                )  # fmt: skip
                fleet.check()
        if trainer.can_train():
            trainer.train_step()
            if trainer.learner.step % interval == 0:
                fleet.new_weights(trainer.learner.step)
        else:
            time.sleep(0.01)
        trainer.maybe_log()


def finish_learner(trainer: Trainer, tailer: DirectoryTailer, fleet: Fleet) -> None:
    """Stop self-play, take the last games it wrote, write the final checkpoint."""
    try:
        fleet.stop()
    finally:
        trainer.add_games(tailer.poll())
        trainer.close()


def train_async(config: RunConfig, paths: RunPaths, resume: bool = False) -> Trainer:
    """The learner in this process, `selfplay.num_actors` actor processes beside it."""
    trainer, tailer = start_learner(config, paths, resume)
    fleet = ActorProcesses(paths, config.selfplay.num_actors or default_num_actors())
    try:
        learn(trainer, tailer, fleet)
    except KeyboardInterrupt:
        print("interrupted: stopping actors and writing a final checkpoint", file=sys.stderr)
    finally:
        finish_learner(trainer, tailer, fleet)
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
    for role, section in (("learner", "training"), ("selfplay", "selfplay")):
        gpus, device = getattr(config.ray, f"{role}_num_gpus"), getattr(config, section).device
        if gpus > 0 and device == "cpu":
            warnings.append(
                f"ray.{role}_num_gpus = {gpus:g} asks Ray for GPUs, but {section}.device = "
                '"cpu" leaves them idle; set it to "auto" or "cuda"'
            )
    return warnings


BACKENDS = ("local", "ray")


def run_training(
    config: RunConfig | None,
    run_dir: Path | None = None,
    sync: bool = False,
    resume: Path | None = None,
    overrides: list[str] = (),
    backend: str = "local",
    address: str | None = None,
) -> Trainer | RayRun:
    """Entry point of `muzero train`: start or resume a run in any mode.

    `backend` "ray" runs on the Ray cluster at `address` (None: one started on this machine) and
    returns the learner's `RayRun`; "local" returns the Trainer.
    """
    if backend not in BACKENDS:
        raise ConfigError(f"unknown backend {backend!r}; choose one of {', '.join(BACKENDS)}")
    if sync and backend != "local":
        raise ConfigError("--sync trains in this one process: it takes no --backend")
    if address is not None and backend != "ray":
        raise ConfigError("--address names a Ray cluster: it needs --backend ray")
    if resume is not None:
        config, paths = resume_run(resume, list(overrides))
        paths.stop_file.unlink(missing_ok=True)
    else:
        paths = prepare_run(config, run_dir)
    print(f"run directory: {paths.root}", file=sys.stderr)
    for warning in config_warnings(config):
        print(f"warning: {warning}", file=sys.stderr)
    if backend == "ray":
        from muzero.distributed.ray_backend import ray_session, train_ray

        # Ray sets its own SIGTERM handler when it connects; ours stops the run cleanly instead.
        with ray_session(address), _sigterm_as_interrupt():
            return train_ray(config, paths, resume=resume is not None)
    train = train_sync if sync else train_async
    with _sigterm_as_interrupt():
        return train(config, paths, resume=resume is not None)
