"""The Ray backend on this machine: a run on 2 CPUs, a lost node, a dead learner, and resumes
across backends. Each test starts its own Ray instance and shuts it down (no raylet outlives it).
"""

import contextlib
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

ray = pytest.importorskip("ray")

from ray.cluster_utils import Cluster  # noqa: E402

from muzero.checkpoint import latest_checkpoint, load_checkpoint  # noqa: E402
from muzero.config import load_config  # noqa: E402
from muzero.distributed.ray_backend import LearnerDied, RayRun, run_namespace  # noqa: E402
from muzero.replay.store import load_directory  # noqa: E402
from muzero.training.run import run_training  # noqa: E402
from muzero.training.rundir import RunPaths, read_learner_status  # noqa: E402
from tests.training.test_run import CONFIG  # noqa: E402
from tests.training.test_run import SMALL as RUN_SMALL  # noqa: E402

# test_run's small run, with weights for the actors every 10 steps and no evaluation.
SMALL = [
    *RUN_SMALL,
    "training.checkpoint_interval=10",
    "training.log_interval_seconds=1",
    "evaluation.games=0",
]


def small_config(*extra: str):
    return load_config(CONFIG, [*SMALL, *extra])


@pytest.fixture
def local_ray():
    ray.init(num_cpus=2, include_dashboard=False)
    yield
    ray.shutdown()


def checkpoint_step(run_dir: Path) -> int:
    path = latest_checkpoint(run_dir / "checkpoints")
    return -1 if path is None else load_checkpoint(path)["step"]


def wait_for(condition, seconds: float = 60.0) -> None:
    deadline = time.monotonic() + seconds
    while not condition():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.1)


def records_by_actor(run_dir: Path, finished: bool = False) -> dict[str, list[int]]:
    """Each actor incarnation's record numbers, from game ids `<actor>-<seed>-<number>`;
    `finished`: the run has ended, and every segment must have been closed."""
    if not (run_dir / "replay").is_dir():
        return {}
    records, warnings = load_directory(run_dir / "replay")
    assert not (finished and warnings), warnings
    out: dict[str, list[int]] = {}
    for record in records:
        actor, _seed, number = record.game_id.rsplit("-", 2)
        out.setdefault(actor, []).append(int(number))
    return {actor: sorted(numbers) for actor, numbers in out.items()}


@contextlib.contextmanager
def training_in_background(config, run_dir: Path, **resume) -> Iterator[dict]:
    """A Ray run of `config` (None with `resume=run_dir, overrides=...`: a resumed run) in a
    thread for the block; it ends by a STOP file at the latest. The dict yielded gets the run's
    "result" or "error" once it has ended."""
    outcome: dict = {}

    def run():
        try:
            outcome["result"] = run_training(
                config, None if resume else run_dir, backend="ray", **resume
            )
        except Exception as e:  # handed to the test, which asserts on it
            outcome["error"] = e

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    try:
        yield outcome
    finally:
        # Before Ray shuts down: a Ray call after that would start a new Ray instance.
        (run_dir / "STOP").touch()
        thread.join(timeout=60)


def test_ray_resumes_a_local_run_with_two_actors_and_evaluation(tmp_path, local_ray):
    """Local to Ray: the learner restores step and games, trains on with two actors (half a
    CPU each) and an evaluation actor, and every record it received is in the store."""
    run_dir = tmp_path / "run"
    local = run_training(small_config("training.training_steps=20"), run_dir, sync=True)
    overrides = [
        "training.training_steps=100000",
        "selfplay.num_actors=2",
        "ray.selfplay_num_cpus=0.5",
        "evaluation.games=2",
        "evaluation.interval_steps=30",
        "evaluation.opponent=random",
    ]

    def ray_actors() -> set[str]:
        return {a for a in records_by_actor(run_dir) if not a.startswith("sync")}

    # Stopped once both actors have delivered and an evaluation has run: one actor process can
    # start seconds after the other, and alone feed the learner for a while.
    with training_in_background(None, run_dir, resume=run_dir, overrides=overrides) as outcome:
        wait_for(lambda: len(ray_actors()) == 2)  # actor0-<pid>, actor1-<pid>
        wait_for(lambda: checkpoint_step(run_dir) >= 60)
    result = outcome["result"]
    assert isinstance(result, RayRun) and result.step >= 60
    assert load_checkpoint(latest_checkpoint(run_dir / "checkpoints"))["step"] == result.step
    by_actor = records_by_actor(run_dir, finished=True)
    assert sum(map(len, by_actor.values())) == result.games > local.games_seen
    assert len(ray_actors()) == 2
    for numbers in by_actor.values():  # none lost between the actor and the store
        assert numbers == list(range(1, len(numbers) + 1))
    metrics = (run_dir / "metrics.jsonl").read_text()
    assert '"eval_opponent_games": 2' in metrics and '"step": 30' in metrics


def test_a_lost_node_restarts_its_actor_and_no_record_is_lost(tmp_path):
    """Ray's test cluster: the learner on the head node, the actor on a second node, which is
    removed mid-run. The actor restarts on a third, training goes on, and the store holds every
    record either incarnation handed over."""
    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 1})
    try:
        ray.init(address=cluster.address)  # before other nodes: the driver joins the head
        node = cluster.add_node(num_cpus=1)
        run_dir = tmp_path / "run"
        config = small_config("training.training_steps=100000", "selfplay.num_actors=1")
        with training_in_background(config, run_dir) as outcome:
            wait_for(lambda: sum(map(len, records_by_actor(run_dir).values())) >= 16)
            cluster.remove_node(node)
            step_at_loss = read_learner_status(RunPaths(run_dir))["step"]
            cluster.add_node(num_cpus=1)
            wait_for(lambda: len(records_by_actor(run_dir)) == 2)  # the restarted actor's
            wait_for(lambda: read_learner_status(RunPaths(run_dir))["step"] > step_at_loss + 5)
    finally:
        ray.shutdown()
        cluster.shutdown()
    result = outcome["result"]
    by_actor = records_by_actor(run_dir, finished=True)
    assert len(by_actor) == 2 and sum(map(len, by_actor.values())) == result.games
    for numbers in by_actor.values():
        assert numbers == list(range(1, len(numbers) + 1))


def test_a_dead_learner_ends_the_run_and_a_local_resume_continues_it(tmp_path, local_ray):
    run_dir = tmp_path / "run"
    config = small_config("training.training_steps=100000", "selfplay.num_actors=1")
    with training_in_background(config, run_dir) as outcome:
        wait_for(lambda: checkpoint_step(run_dir) >= 10)
        # learner.json is written on its own clock: kill once it has counted games too.
        wait_for(lambda: (read_learner_status(RunPaths(run_dir)) or {}).get("games", 0) > 0)
        ray.kill(ray.get_actor("learner", namespace=run_namespace(RunPaths(run_dir))))
        wait_for(lambda: bool(outcome))
    error = outcome["error"]
    assert isinstance(error, LearnerDied) and f"--resume {run_dir}" in str(error)
    status = read_learner_status(RunPaths(run_dir))
    records, _ = load_directory(run_dir / "replay")
    assert len(records) >= status["games"] > 0  # written before the learner counted them
    step = load_checkpoint(latest_checkpoint(run_dir / "checkpoints"))["step"]
    resumed = run_training(
        None, sync=True, resume=run_dir, overrides=[f"training.training_steps={step + 10}"]
    )
    assert resumed.learner.step == step + 10 and resumed.games_seen >= len(records)
