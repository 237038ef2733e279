"""Self-play actors: the actor processes of an asynchronous run, and the actor of a synchronous one.

An actor process plays with the newest checkpoint of the run directory and writes its games to the
replay store there; it never talks to the learner directly (see `muzero.training.rundir`).
"""

from __future__ import annotations

import multiprocessing as mp
import os
import signal
import sys
import time
from multiprocessing.context import SpawnProcess
from multiprocessing.synchronize import Event
from pathlib import Path

import numpy as np

from muzero.checkpoint import latest_checkpoint, load_checkpoint
from muzero.config import RunConfig, load_config
from muzero.environment import build_network, make_game, make_search
from muzero.networks import MuZeroNetwork
from muzero.replay.store import GameWriter
from muzero.runtime import configure_torch, resolve_device
from muzero.training.rundir import (
    RunPaths,
    make_game_writer,
    read_learner_status,
    selfplay_should_wait,
)
from muzero.training.selfplay import SelfPlayActor


def make_selfplay_actor(
    config: RunConfig, network: MuZeroNetwork, seed: int, name: str
) -> SelfPlayActor:
    """A self-play actor over `network`, searching on the device the network's weights are on."""
    game = make_game(config, config.selfplay.games_per_actor, seed=seed)
    search = make_search(config, network, str(next(network.parameters()).device))
    return SelfPlayActor(game, search, config, np.random.default_rng(seed), name=name)


def start_actor(
    config: RunConfig, network: MuZeroNetwork, paths: RunPaths, seed: int, name: str
) -> tuple[SelfPlayActor, GameWriter]:
    """A self-play actor over `network` and the segment writer it sends its games to."""
    actor = make_selfplay_actor(config, network, seed, name)
    return actor, make_game_writer(config, paths, actor.name)


def actor_seed(config: RunConfig, index: int) -> int:
    """A seed for actor `index` that differs between actors and between restarts of one."""
    return config.seed + 1000 * (index + 1) + int(time.time()) % 1000


def actor_main(run_dir: str, index: int, stop: Event) -> None:
    """An actor process: play games with the newest checkpoint and write them to the store."""
    configure_torch()
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the learner decides when to stop
    paths = RunPaths(Path(run_dir))
    config = load_config(paths.config)
    network, _ = build_network(config)
    network.to(resolve_device(config.selfplay.device))
    seed = actor_seed(config, index)
    actor, writer = start_actor(config, network, paths, seed, name=f"actor{index}-{os.getpid()}")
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
            if t.train_ratio > 0 and time.time() - last_status >= 0.1:
                last_status = time.time()
                status = read_learner_status(paths)
                waiting = status is not None and selfplay_should_wait(
                    status["step"], status["positions"], t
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


def start_actor_processes(paths: RunPaths, num_actors: int) -> tuple[Event, list[SpawnProcess]]:
    """Start `num_actors` actor processes on the run; set the returned event to stop them."""
    ctx = mp.get_context("spawn")
    stop = ctx.Event()
    actors = [
        ctx.Process(target=actor_main, args=(str(paths.root), i, stop), daemon=True)
        for i in range(num_actors)
    ]
    for p in actors:
        p.start()
    return stop, actors


def stop_actor_processes(stop: Event, actors: list[SpawnProcess]) -> None:
    """Ask the actors to finish their segments and leave; terminate any still there after 30 s."""
    stop.set()
    for p in actors:
        p.join(timeout=30)
        if p.is_alive():
            p.terminate()
