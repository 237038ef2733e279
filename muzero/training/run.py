"""Training runs: start or resume one, synchronous (one process), asynchronous (actor processes),
or on a Ray cluster.

Local actors and the learner meet only in the run directory (`muzero.training.rundir`): an actor
reads `checkpoints/latest` and writes games; the learner tails `replay/` and writes checkpoints.
`--sync` runs both in turns in one process and is reproducible from the seed. `--backend ray`
runs them as Ray actors (muzero/distributed/ray_backend.py), imported only then. `--offline STORE`
trains on a fixed dataset (`muzero.training.offline`): alone, with no actor at all, or beside
self-play under `replay.offline_fraction` < 1.
"""

from __future__ import annotations

import contextlib
import functools
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Protocol

import games
from muzero.checkpoint import latest_checkpoint
from muzero.config import ConfigError, RunConfig
from muzero.environment import make_game
from muzero.replay.store import DirectoryTailer
from muzero.runtime import configure_torch
from muzero.training.actors import (
    default_num_actors,
    start_actor,
    start_actor_processes,
    stop_actor_processes,
)
from muzero.training.offline import MANIFEST as OFFLINE_MANIFEST
from muzero.training.offline import (
    Dataset,
    OfflineTrainer,
    link_dataset,
    open_dataset,
    read_dataset,
)
from muzero.training.rundir import (
    RunPaths,
    prepare_run,
    resume_run,
    selfplay_should_wait,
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


TrainerFactory = Callable[[RunConfig, RunPaths, bool], Trainer]


def train_sync(
    config: RunConfig, paths: RunPaths, resume: bool = False, make_trainer: TrainerFactory = Trainer
) -> Trainer:
    """Self-play and training in turns in one process; reproducible from `config.seed`."""
    configure_torch()
    trainer = make_trainer(config, paths, resume)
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
    config: RunConfig, paths: RunPaths, resume: bool, trainer_class: TrainerFactory = Trainer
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
        selfplay_waiting = selfplay_should_wait(
            trainer.learner.step, trainer.buffer.positions_added, trainer.config.training
        )
        learner_waiting = not trainer.can_train()
        if not learner_waiting:
            trainer.train_step()
            if trainer.learner.step % interval == 0:
                fleet.new_weights(trainer.learner.step)
        else:
            time.sleep(0.01)
        trainer.waits.tick(learner_waiting, selfplay_waiting)
        trainer.maybe_log()


def finish_learner(trainer: Trainer, tailer: DirectoryTailer, fleet: Fleet) -> None:
    """Stop self-play, take the last games it wrote, write the final checkpoint."""
    try:
        fleet.stop()
    finally:
        trainer.add_games(tailer.poll())
        trainer.close()


def train_async(
    config: RunConfig, paths: RunPaths, resume: bool = False, make_trainer: TrainerFactory = Trainer
) -> Trainer:
    """The learner in this process, `selfplay.num_actors` actor processes beside it."""
    trainer, tailer = start_learner(config, paths, resume, make_trainer)
    fleet = ActorProcesses(paths, config.selfplay.num_actors or default_num_actors())
    try:
        learn(trainer, tailer, fleet)
    except KeyboardInterrupt:
        print("interrupted: stopping actors and writing a final checkpoint", file=sys.stderr)
    finally:
        finish_learner(trainer, tailer, fleet)
    return trainer


def train_offline(
    config: RunConfig, paths: RunPaths, resume: bool, dataset: Dataset
) -> OfflineTrainer:
    """The learner alone on a fixed dataset: no actor, no self-play, until the last step."""
    configure_torch()
    trainer = OfflineTrainer(config, paths, resume, dataset)
    try:
        while not trainer.done() and not stop_requested(paths):
            trainer.train_step()
            trainer.maybe_log()
    except KeyboardInterrupt:
        print("interrupted: writing a final checkpoint", file=sys.stderr)
    finally:
        trainer.close()
    return trainer


def prepare_offline(
    config: RunConfig, paths: RunPaths | None, stores: Sequence[str | Path]
) -> Dataset | None:
    """The dataset of an offline run: read from `stores` for a new run (`paths` None), else the
    one an existing run linked (None for an online run); its warnings printed."""
    if paths is None:
        dataset = read_dataset(stores, config, make_game(config, 1, seed=config.seed))
    else:
        dataset = open_dataset(paths, config)
        if dataset is None:
            return None
    for warning in dataset.warnings:
        print(f"warning: {warning}", file=sys.stderr)
    dataset.warnings = []
    mode = (
        f"beside self-play, {config.replay.offline_fraction:g} of each batch"
        if dataset.mixed
        else "offline only, no self-play"
    )
    print(
        f"offline dataset: {dataset.num_games} games, {dataset.num_positions} positions from "
        f"{len(dataset.files)} file(s); {mode}",
        file=sys.stderr,
    )
    return dataset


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


def _check_offline(config: RunConfig, backend: str, offline: bool) -> None:
    """ConfigError where the offline settings do not fit the run: a fraction without a dataset,
    or a dataset on Ray."""
    if not offline and config.replay.offline_fraction < 1:
        raise ConfigError(
            f"replay.offline_fraction = {config.replay.offline_fraction:g} is the share of each "
            "batch drawn from an offline dataset: give one with --offline STORE"
        )
    if offline and backend != "local":
        raise ConfigError("--offline trains on this machine: it takes no --backend ray")


def run_training(
    config: RunConfig | None,
    run_dir: Path | None = None,
    sync: bool = False,
    resume: Path | None = None,
    overrides: list[str] = (),
    backend: str = "local",
    address: str | None = None,
    offline: Sequence[str | Path] = (),
) -> Trainer | RayRun:
    """Entry point of `muzero train`: start or resume a run in any mode.

    `backend` "ray" runs on the Ray cluster at `address` (None: one started on this machine) and
    returns the learner's `RayRun`; "local" returns the Trainer. `offline` stores start an
    offline run on them (a resumed one keeps its own).
    """
    if backend not in BACKENDS:
        raise ConfigError(f"unknown backend {backend!r}; choose one of {', '.join(BACKENDS)}")
    if sync and backend != "local":
        raise ConfigError("--sync trains in this one process: it takes no --backend")
    if address is not None and backend != "ray":
        raise ConfigError("--address names a Ray cluster: it needs --backend ray")
    if resume is not None:
        if offline:
            raise ConfigError(
                "--offline starts a run on its stores; an offline run resumes with --resume "
                "RUN_DIR alone and keeps its dataset"
            )
        config, paths = resume_run(resume, list(overrides))
        paths.stop_file.unlink(missing_ok=True)
        _check_offline(config, backend, offline=(paths.root / OFFLINE_MANIFEST).exists())
        dataset = prepare_offline(config, paths, ())
    else:
        _check_offline(config, backend, offline=bool(offline))
        # Read before the run directory exists: unusable data leaves no directory behind.
        dataset = prepare_offline(config, None, offline) if offline else None
        paths = prepare_run(config, run_dir)
        if dataset is not None:
            link_dataset(dataset, paths)
    print(f"run directory: {paths.root}", file=sys.stderr)
    for warning in config_warnings(config):
        print(f"warning: {warning}", file=sys.stderr)
    if dataset is not None:
        with _sigterm_as_interrupt():
            if not dataset.mixed:
                return train_offline(config, paths, resume is not None, dataset)
            train = train_sync if sync else train_async
            make = functools.partial(OfflineTrainer, dataset=dataset)
            return train(config, paths, resume is not None, make)
    if backend == "ray":
        from muzero.distributed.ray_backend import ray_session, train_ray

        # Ray sets its own SIGTERM handler when it connects; ours stops the run cleanly instead.
        with ray_session(address), _sigterm_as_interrupt():
            return train_ray(config, paths, resume=resume is not None)
    train = train_sync if sync else train_async
    with _sigterm_as_interrupt():
        return train(config, paths, resume=resume is not None)
