"""The Ray backend of `muzero train --backend ray`: self-play and evaluation run as Ray actors,
the learner as a Ray actor on the node of the run directory, with the store's writer beside it.

- `SelfPlayWorker`: one `SelfPlayActor`, playing with the weights the learner last sent (one
  `ray.put` per update, a reference to every actor) and sending each move's finished records to
  the writer.
- `StoreWriter`: on the learner's node; writes every record it receives with one `GameWriter`
  per actor into `replay/`, the segments the local backend writes, so `--resume` and
  `muzero replay` read them alike.
- `EvaluationWorker`: the in-training `Evaluation`, on the weights the learner sends it.
- `LearnerWorker`: the run's `Trainer` in the local backend's learner loop
  (`muzero.training.run.learn`): it tails the store, trains and checkpoints.

Backpressure: an actor keeps at most `ray.calls_in_flight` batches unacknowledged by the
writer, and the writer holds its acknowledgements while the learner lags the training ratio
(`selfplay_should_wait` on `learner.json`, as local actors read it), so an actor waits and the
records in flight stay bounded. An actor that dies is restarted by Ray (`ray.max_restarts`) and
sent the current weights; a learner that dies ends the run (`LearnerDied`). docs/distributed.md
describes the roles, the ratio and the scaling model.
"""

from __future__ import annotations

import collections
import contextlib
import hashlib
import os
import sys
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import ray
import torch
from ray.exceptions import ActorUnavailableError, RayActorError
from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

from muzero.config import RunConfig
from muzero.distributed.batches import pack
from muzero.distributed.resources import num_selfplay_actors, role_resources
from muzero.distributed.writer import StoreWriter
from muzero.environment import build_network
from muzero.networks import MuZeroNetwork
from muzero.runtime import configure_torch, resolve_device
from muzero.training.actors import actor_seed, make_selfplay_actor
from muzero.training.run import finish_learner, learn, start_learner
from muzero.training.rundir import RunPaths
from muzero.training.trainer import Evaluation, Trainer

Weights = dict[str, np.ndarray]

# How long the end of a run waits for the actors to hand over their last records.
_STOP_SECONDS = 30.0


def network_weights(network: torch.nn.Module) -> Weights:
    """The network's state as numpy arrays on the CPU: what one `ray.put` per update sends."""
    return {k: v.detach().cpu().numpy() for k, v in network.state_dict().items()}


def load_weights(network: torch.nn.Module, weights: Weights) -> None:
    """Copy `network_weights` output into `network`, on whatever device it lives."""
    # torch.tensor copies: arrays from the object store are read-only views.
    network.load_state_dict({k: torch.tensor(v) for k, v in weights.items()})


def here() -> NodeAffinitySchedulingStrategy:
    """Scheduling on the node of the calling process, and nowhere else."""
    return NodeAffinitySchedulingStrategy(ray.get_runtime_context().get_node_id(), soft=False)


class SelfPlayWorker:
    """A Ray actor: one self-play actor that sends its records to the `StoreWriter`. Threads:
    `run` plays; `set_weights`, `name` and `stop` answer beside it."""

    def __init__(self, config: RunConfig, index: int):
        """Build actor `index` on `selfplay.device`; `run` plays once `set_weights` gave weights."""
        configure_torch()  # one torch thread: the actor's share of its node is its CPUs
        network, _ = build_network(config)
        network.to(resolve_device(config.selfplay.device))
        self.network: MuZeroNetwork = network
        self.calls_in_flight = config.ray.calls_in_flight
        name = f"actor{index}-{os.getpid()}"
        self.actor = make_selfplay_actor(config, network, actor_seed(config, index), name)
        self._weights: tuple[int, Weights] | None = None
        self._loaded: tuple[int, Weights] | None = None
        self._stop = threading.Event()
        self._running = threading.Lock()

    def name(self) -> str:
        """The actor's name in the store (`actor<index>-<pid>`)."""
        return self.actor.name

    def set_weights(self, step: int, weights: Weights) -> None:
        """Play with the weights of training step `step` from the next move on."""
        self._weights = (step, weights)  # loaded by `run`'s thread, between two moves

    def stop(self) -> None:
        """Ask `run` to hand over its last records and return."""
        self._stop.set()

    def run(self, writer: ray.actor.ActorHandle) -> int:
        """Play, and send every move's finished records to `writer`, until `stop`; returns the
        records sent. A second call while one runs returns at once."""
        if not self._running.acquire(blocking=False):
            return 0
        try:
            acks: collections.deque[ray.ObjectRef] = collections.deque()
            while not self._stop.is_set():
                if self._weights is not self._loaded:
                    self._load(self._weights)
                if self._loaded is None:
                    time.sleep(0.01)
                    continue
                records = self.actor.play_move()
                if records:
                    acks.append(writer.write.remote(self.actor.name, pack(records)))
                    if len(acks) >= self.calls_in_flight:
                        ray.get(acks.popleft())  # the writer holds it while the learner lags
            ray.get(list(acks))
            return self.actor.records_sent
        finally:
            self._running.release()

    def _load(self, weights: tuple[int, Weights] | None) -> None:
        if weights is not None:
            step, state = weights
            load_weights(self.network, state)
            self.actor.checkpoint_step = self.actor.training_step = step
        self._loaded = weights


class EvaluationWorker:
    """A Ray actor: in-training evaluation on `selfplay.device`, of the weights it is sent."""

    def __init__(self, config: RunConfig):
        """Build the network and the evaluation's search and games."""
        configure_torch()
        network, _ = build_network(config)
        device = resolve_device(config.selfplay.device)
        network.to(device)
        self.network = network
        self.evaluation = Evaluation(config, network, device)
        self.rng = np.random.default_rng(config.seed + 20_000)

    def evaluate(self, step: int, weights: Weights) -> dict[str, float]:
        """`Evaluation.run` on the weights of training step `step`."""
        load_weights(self.network, weights)
        return self.evaluation.run(step, self.rng)


class RayFleet:
    """The self-play side of a Ray run (a `muzero.training.run.Fleet`): the actors, the writer
    beside the learner, and the weights they were last sent."""

    def __init__(
        self, config: RunConfig, paths: RunPaths, trainer: Trainer, namespace: str, actors: int
    ):
        """Start the writer on this node and `actors` self-play actors wherever Ray puts them."""
        self.config, self.network = config, trainer.network
        # The writer takes no CPU from the actors' count: its work is a fraction of theirs.
        self.writer = (
            ray.remote(StoreWriter)
            .options(num_cpus=0, scheduling_strategy=here(), name="writer", namespace=namespace)
            .remote(config, str(paths.root))
        )
        options = {
            **role_resources(config, "selfplay"),
            "max_restarts": config.ray.max_restarts,
            "max_concurrency": 4,  # run, set_weights, name, stop
            "namespace": namespace,
        }
        remote = ray.remote(SelfPlayWorker)
        self.actors = [
            remote.options(name=f"selfplay-{i}", **options).remote(config, i) for i in range(actors)
        ]
        self.deaths = [0] * actors
        self.runs: list[ray.ObjectRef | None] = [None] * actors
        self.names: list[ray.ObjectRef | None] = [None] * actors
        self.new_weights(trainer.learner.step)
        for i in range(actors):
            self._start(i)

    def live(self) -> list[int]:
        """The actors not lost for good (restarts left, or no limit)."""
        limit = self.config.ray.max_restarts
        return [i for i in range(len(self.actors)) if limit < 0 or self.deaths[i] <= limit]

    def _start(self, i: int) -> None:
        # Calls to an actor that Ray is restarting wait for the new process.
        actor = self.actors[i]
        actor.set_weights.remote(self.step, self.weights)
        self.names[i] = actor.name.remote()
        self.runs[i] = actor.run.remote(self.writer)

    def new_weights(self, step: int) -> None:
        """Put the learner's weights in the object store once; send every actor a reference."""
        self.step, self.weights = step, ray.put(network_weights(self.network))
        for i in self.live():
            self.actors[i].set_weights.remote(step, self.weights)

    def check(self) -> None:
        """Start `run` again on every actor Ray restarted; raise once none is left."""
        for i in self.live():
            call = self.runs[i]
            if call is None or not ray.wait([call], timeout=0)[0]:
                continue
            try:
                ray.get(call)
            except RayActorError as e:
                # Unreachable is not dead: a restart, or a network fault, may end it.
                self.deaths[i] += not isinstance(e, ActorUnavailableError)
                name = self._name(i)
                print(
                    f"self-play actor {i} ({name or 'not started'}) was lost "
                    f"({type(e).__name__}); Ray restarts it",
                    file=sys.stderr,
                )
                if name:
                    self.writer.close_actor.remote(name)
            else:
                # A second `run` on an actor that was only unreachable returns at once while
                # the first plays on; a new call watches the actor in its place.
                self.runs[i] = self.actors[i].run.remote(self.writer)
                continue
            self.runs[i] = None
            if i in self.live():
                self._start(i)
        if not self.live():
            raise RuntimeError(
                f"every self-play actor died more than ray.max_restarts = "
                f"{self.config.ray.max_restarts} times; see their errors above"
            )

    def _name(self, i: int) -> str | None:
        call = self.names[i]
        if call is None or not ray.wait([call], timeout=0)[0]:
            return None
        try:
            return ray.get(call)
        except RayActorError:
            return None

    def stop(self) -> None:
        """Stop the actors once they handed over their last records; finish every segment."""
        self.writer.release.remote()
        for actor in self.actors:
            actor.stop.remote()
        runs = [call for call in self.runs if call is not None]
        if runs:
            ray.wait(runs, num_returns=len(runs), timeout=_STOP_SECONDS)
        ray.get(self.writer.close.remote())
        for actor in self.actors:
            ray.kill(actor, no_restart=True)
        ray.kill(self.writer, no_restart=True)


class _RayTrainer(Trainer):
    """A Trainer whose evaluations run on an `EvaluationWorker`, one at a time, while it trains."""

    evaluator: ray.actor.ActorHandle | None = None
    _pending_evaluation: tuple[int, ray.ObjectRef] | None = None

    def maybe_evaluate(self) -> None:
        """Send the evaluation network's weights to the evaluator when an evaluation is due."""
        if self.evaluator is None or not self.evaluation_due():
            return
        if self._pending_evaluation is not None:
            print(
                f"skipping the evaluation of step {self.learner.step}: the one of step "
                f"{self._pending_evaluation[0]} is still running",
                file=sys.stderr,
            )
            return
        weights = ray.put(network_weights(self._evaluation_network()))
        call = self.evaluator.evaluate.remote(self.learner.step, weights)
        self._pending_evaluation = (self.learner.step, call)

    def collect_evaluation(self, timeout: float = 0.0) -> None:
        """Log the evaluation in flight if it has finished (waiting up to `timeout` s)."""
        if self._pending_evaluation is None:
            return
        step, call = self._pending_evaluation
        if not ray.wait([call], timeout=timeout)[0]:
            return
        self._pending_evaluation = None
        try:
            self.record_evaluation(step, ray.get(call))
        except RayActorError as e:
            print(f"the evaluation of step {step} was lost ({type(e).__name__})", file=sys.stderr)

    def maybe_log(self, extra: dict[str, float] | None = None, force: bool = False) -> None:
        """Log a finished evaluation first, then as `Trainer.maybe_log`."""
        self.collect_evaluation()
        super().maybe_log(extra, force)

    def close(self) -> None:
        """Wait for the evaluation in flight, end the evaluator, then as `Trainer.close`."""
        if self.evaluator is not None:
            self.collect_evaluation(timeout=600.0)
            ray.kill(self.evaluator, no_restart=True)
        super().close()


@dataclass(frozen=True)
class RayRun:
    """Where a Ray run ended: the learner's step, the records it received, positions added."""

    step: int
    games: int
    positions: int


class LearnerWorker:
    """A Ray actor on the node of the run directory: the run's Trainer, which starts the writer,
    the self-play actors and the evaluator. Two threads: `run`, and `stop` beside it."""

    def __init__(self):
        """Nothing runs before `run`."""
        self._stop = threading.Event()

    def stop(self) -> None:
        """Ask `run` to finish: stop self-play, take its last games, checkpoint, return."""
        self._stop.set()

    def run(
        self, config: RunConfig, root: str, resume: bool, namespace: str, num_actors: int
    ) -> RayRun:
        """Train until the last step, a STOP file or `stop`, as the local learner does."""
        paths = RunPaths(Path(root))
        trainer, tailer = start_learner(config, paths, resume, _RayTrainer)
        assert isinstance(trainer, _RayTrainer)
        if config.evaluation.games > 0:
            trainer.evaluator = (
                ray.remote(EvaluationWorker)
                .options(**role_resources(config, "evaluation"), max_restarts=-1)
                .remote(config)
            )
        fleet = RayFleet(config, paths, trainer, namespace, num_actors)
        try:
            learn(trainer, tailer, fleet, self._stop.is_set)
        finally:
            finish_learner(trainer, tailer, fleet)
        return RayRun(trainer.learner.step, trainer.games_seen, trainer.buffer.positions_added)


class LearnerDied(RuntimeError):
    """The learner actor of a Ray run died; the run directory keeps what it had written."""


def run_namespace(paths: RunPaths) -> str:
    """The Ray namespace of a run's named actors (`learner`, `selfplay-<i>`): one per run dir."""
    digest = hashlib.sha1(str(paths.root.resolve()).encode()).hexdigest()[:10]
    return f"muzero-{paths.root.name}-{digest}"


@contextlib.contextmanager
def ray_session(address: str | None) -> Iterator[None]:
    """Connect to the Ray cluster at `address` (None: start one on this machine) for the block;
    a connection made before is used as it is and left open."""
    if ray.is_initialized():
        yield
        return
    if address is None:
        # Ray runs its workers at nice 15 by default; the run's actors are the machine's work,
        # as the local backend's processes are, so they run at the usual priority.
        os.environ.setdefault("RAY_worker_niceness", "0")
    ray.init(address=address, include_dashboard=False)
    try:
        yield
    finally:
        ray.shutdown()


def train_ray(config: RunConfig, paths: RunPaths, resume: bool = False) -> RayRun:
    """Run the learner as a Ray actor on this node and wait for it; within `ray_session`."""
    namespace = run_namespace(paths)
    num_actors = num_selfplay_actors(config, ray.cluster_resources())
    print(
        f"ray: {num_actors} self-play actors, the learner on this node "
        f"({ray.util.get_node_ip_address()})",
        file=sys.stderr,
    )
    here = ray.get_runtime_context().get_node_id()
    learner = (
        ray.remote(LearnerWorker)
        .options(
            name="learner",
            namespace=namespace,
            max_concurrency=2,  # `stop` runs beside `run`
            scheduling_strategy=NodeAffinitySchedulingStrategy(node_id=here, soft=False),
            **role_resources(config, "learner"),
        )
        .remote()
    )
    call = learner.run.remote(config, str(paths.root.resolve()), resume, namespace, num_actors)
    try:
        try:
            return _wait(call)
        except KeyboardInterrupt:
            print("interrupted: stopping actors and writing a final checkpoint", file=sys.stderr)
            learner.stop.remote()
            return _wait(call)
    except RayActorError as e:
        raise LearnerDied(
            f"the learner of {paths.root} died ({type(e).__name__}); its store keeps every game "
            f"it received and checkpoints/ its last checkpoint: continue the run with "
            f"`muzero train --resume {paths.root}`, with or without --backend ray"
        ) from None
    finally:
        ray.kill(learner, no_restart=True)


def _wait(call: ray.ObjectRef) -> RayRun:
    # Waiting a second at a time lets Python run its signal handlers (Ctrl-C, SIGTERM) between.
    while not ray.wait([call], timeout=1.0)[0]:
        pass
    return ray.get(call)
