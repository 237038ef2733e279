"""End-to-end tic-tac-toe runs: sync training lowers the loss, resume continues, clear errors."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
from mcap.reader import make_reader

from muzero.checkpoint import CheckpointError, latest_checkpoint, load_checkpoint
from muzero.cli import main
from muzero.config import load_config
from muzero.replay.store import load_directory
from muzero.training.run import config_warnings, run_training

CONFIG = Path(__file__).parents[2] / "configs" / "tictactoe.toml"
SMALL = [
    "search.num_simulations=4",
    "selfplay.games_per_actor=16",
    "training.batch_size=32",
    "training.min_replay_positions=50",
    "training.checkpoint_interval=20",
    "training.log_interval_seconds=0",
    "training.train_ratio=0.2",
]


def small_config(*extra: str):
    return load_config(CONFIG, [*SMALL, *extra])


def read_metrics(run_dir: Path) -> list[dict]:
    lines = (run_dir / "metrics.jsonl").read_text().splitlines()
    return [json.loads(line) for line in lines]


def test_sync_run_lowers_the_loss_and_writes_everything(tmp_path):
    run_dir = tmp_path / "run"
    # Without the config's symmetry augmentation, whose harder targets slow the first 150 steps'
    # drop to about 0.8x (the other tests here keep it on).
    config = small_config("training.training_steps=150", "replay.augment_symmetries=false")
    trainer = run_training(config, run_dir, sync=True)
    assert trainer.learner.step == 150
    losses = [m["loss"] for m in read_metrics(run_dir) if "loss" in m]
    assert sum(losses[-10:]) / 10 < 0.8 * sum(losses[:10]) / 10
    assert load_checkpoint(latest_checkpoint(run_dir / "checkpoints"))["step"] == 150
    records, warnings = load_directory(run_dir / "replay")
    assert not warnings and len(records) == trainer.games_seen > 0
    assert load_config(run_dir / "config.toml") == trainer.config


def test_prioritized_run_logs_the_effective_sample_fraction(tmp_path):
    config = small_config("training.training_steps=10", "replay.prioritized=true")
    run_training(config, tmp_path / "run", sync=True)
    ess = [m["replay_ess"] for m in read_metrics(tmp_path / "run") if "replay_ess" in m]
    assert ess and all(0.0 < f <= 1.0 for f in ess)


def test_sync_run_is_reproducible(tmp_path):
    config = small_config("training.training_steps=30")
    a = run_training(config, tmp_path / "a", sync=True)
    b = run_training(config, tmp_path / "b", sync=True)
    for p, q in zip(a.network.parameters(), b.network.parameters(), strict=True):
        assert torch.equal(p, q)


def test_sync_run_with_the_consistency_loss(tmp_path):
    """EfficientZero's consistency end to end: batches carry next observations (with the
    config's symmetry augmentation on), the loss falls below 0 and is logged."""
    config = small_config(
        "training.training_steps=100",
        "network.projection_size=32",
        "training.consistency_loss_weight=2.0",
    )
    trainer = run_training(config, tmp_path / "run", sync=True)
    assert trainer.learner.step == 100
    consistency = [m["consistency_loss"] for m in read_metrics(tmp_path / "run") if "loss" in m]
    assert len(consistency) >= 100 and all(-1.0 <= c <= 1.0 for c in consistency)
    # Mean cosine similarity from about 0 to over 0.2 (0.3 measured) in 100 steps.
    assert sum(consistency[:10]) / 10 > -0.1 and sum(consistency[-10:]) / 10 < -0.2


def test_resume_continues_step_count_optimizer_and_replay(tmp_path):
    run_dir = tmp_path / "run"
    first = run_training(small_config("training.training_steps=40"), run_dir, sync=True)
    games_before = first.games_seen
    resumed = run_training(
        None, sync=True, resume=run_dir, overrides=["training.training_steps=80"]
    )
    assert resumed.learner.step == 80
    assert resumed.games_seen > games_before
    payload = load_checkpoint(latest_checkpoint(run_dir / "checkpoints"))
    assert payload["step"] == 80 and payload["optimizer"]["state"]


def test_resume_keeps_the_target_network_and_its_refresh_cycle(tmp_path):
    run_dir = tmp_path / "run"
    target = ["replay.value_bootstrap=target", "training.target_update_interval=25"]
    first = run_training(small_config("training.training_steps=40", *target), run_dir, sync=True)
    saved = load_checkpoint(latest_checkpoint(run_dir / "checkpoints"))["target"]
    assert saved["step"] == 25  # made at step 0, refreshed at 25
    for name, tensor in first.learner.target_network.state_dict().items():
        assert torch.equal(saved["model"][name], tensor)
    resumed = run_training(
        None, sync=True, resume=run_dir, overrides=["training.training_steps=60"]
    )
    # Refreshed at 50, 25 steps after the saved refresh; a fresh theta^- at 40 would say 40.
    assert resumed.learner.target_state()["step"] == 50
    plain = run_training(small_config("training.training_steps=20"), tmp_path / "plain", sync=True)
    assert plain.learner.target_state() is None
    assert "target" not in load_checkpoint(latest_checkpoint(tmp_path / "plain" / "checkpoints"))


@pytest.mark.parametrize(("before", "after"), [("adam", "adamw"), ("sgd", "adam")])
def test_resume_with_another_optimizer_restarts_it_and_warns(tmp_path, capsys, before, after):
    run_dir = tmp_path / "run"
    config = small_config("training.training_steps=20", f"training.optimizer={before}")
    run_training(config, run_dir, sync=True)
    resumed = run_training(
        None,
        sync=True,
        resume=run_dir,
        overrides=["training.training_steps=30", f"training.optimizer={after}"],
    )
    assert resumed.learner.step == 30
    err = capsys.readouterr().err
    assert f"training.optimizer = {before!r} does not fit training.optimizer = {after!r}" in err


@pytest.mark.parametrize(
    ("step_records", "images", "topics"),
    [
        ("light", "auto", {"/arrays", "/game", "/step"}),
        ("none", "on", {"/arrays", "/game", "/image"}),
    ],
)
def test_viewing_channels_follow_the_selfplay_config(tmp_path, step_records, images, topics):
    """selfplay.step_records and selfplay.images decide the store's viewing channels; the games
    load the same either way."""
    config = small_config(
        "training.training_steps=5",
        f"selfplay.step_records={step_records}",
        f"selfplay.images={images}",
    )
    trainer = run_training(config, tmp_path / "run", sync=True)
    segments = sorted((tmp_path / "run" / "replay").glob("*.mcap"))
    assert segments
    with open(segments[0], "rb") as f:
        summary = make_reader(f).get_summary()
    assert {c.topic for c in summary.channels.values()} == topics
    records, warnings = load_directory(tmp_path / "run" / "replay")
    assert not warnings and len(records) == trainer.games_seen > 0


def test_existing_run_dir_is_not_overwritten(tmp_path, capsys):
    run_dir = tmp_path / "run"
    run_training(small_config("training.training_steps=1"), run_dir, sync=True)
    code = main(["train", str(CONFIG), "--run-dir", str(run_dir), "--sync"])
    assert code == 2
    assert "already holds a run; use --resume" in capsys.readouterr().err


def test_cli_reports_bad_config_in_one_line(tmp_path, capsys):
    code = main(
        ["train", str(CONFIG), "--run-dir", str(tmp_path / "r"), "--set", "search.num_simulatons=3"]
    )
    err = capsys.readouterr().err
    assert code == 2 and "did you mean 'search.num_simulations'" in err
    assert "Traceback" not in err


def test_damaged_checkpoint_is_named(tmp_path):
    bad = tmp_path / "checkpoint-00000001.pt"
    bad.write_bytes(b"not a checkpoint")
    with pytest.raises(CheckpointError, match="checkpoint-00000001.pt: not a readable checkpoint"):
        load_checkpoint(bad)


def _start_async_run(run_dir: Path) -> subprocess.Popen:
    command = [sys.executable, "-m", "muzero.cli", "train", str(CONFIG), "--run-dir", str(run_dir)]
    for item in [*SMALL, "selfplay.num_actors=1", "training.training_steps=100000"]:
        command += ["--set", item]
    return subprocess.Popen(
        command,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )


def _wait_for_step(run_dir: Path, step: int) -> None:
    # Generous: on a loaded machine the learner may take minutes to reach the step.
    deadline = time.time() + 300
    while time.time() < deadline:
        checkpoint = latest_checkpoint(run_dir / "checkpoints")
        if checkpoint is not None and load_checkpoint(checkpoint)["step"] >= step:
            return
        time.sleep(0.5)


@pytest.mark.parametrize("stop_signal", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_async_run_with_an_actor_process_and_clean_interrupt(tmp_path, stop_signal):
    """The default mode: actor processes meet the learner in the run directory; Ctrl-C or kill
    stops it with a final checkpoint."""
    run_dir = tmp_path / "run"
    process = _start_async_run(run_dir)
    _wait_for_step(run_dir, 40)
    process.send_signal(stop_signal)
    output = process.communicate(timeout=60)[0].decode()
    assert process.returncode == 0, output
    assert "interrupted" in output
    final = load_checkpoint(latest_checkpoint(run_dir / "checkpoints"))
    assert final["step"] >= 40
    assert not list((run_dir / "replay").glob("*.tmp")), "actors closed their segments"
    records, warnings = load_directory(run_dir / "replay")
    assert records and not warnings
    # The progress line and metrics say what share of the time each side waited on the other.
    assert "waiting: learner" in output
    metrics = read_metrics(run_dir)
    shares = [(m["learner_wait"], m["selfplay_wait"]) for m in metrics if "learner_wait" in m]
    assert shares and all(0 <= a <= 1 and 0 <= b <= 1 for a, b in shares)


def _running(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError):
        return False
    return state not in ("Z", "X")  # an unreaped zombie has exited


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads /proc")
def test_actors_leave_when_the_learner_is_killed(tmp_path):
    run_dir = tmp_path / "run"
    process = _start_async_run(run_dir)
    _wait_for_step(run_dir, 5)
    # Segment names carry the actor's pid: actor{index}-{pid}-{seq}.
    (segment, *_) = sorted((run_dir / "replay").glob("actor0-*"))
    actor_pid = int(segment.name.split("-")[1])
    assert _running(actor_pid)
    process.kill()
    process.communicate(timeout=60)
    deadline = time.time() + 60
    while _running(actor_pid) and time.time() < deadline:
        time.sleep(0.2)
    assert not _running(actor_pid), "the actor outlived its learner"


def test_single_player_game_without_a_temperature_schedule_warns():
    minatar = load_config(None, ["game.name=MinAtar/Breakout-v0"])
    (warning,) = config_warnings(minatar)
    assert "greedily after move 30" in warning and "temperature_schedule" in warning
    sampled = load_config(
        None, ["game.name=MinAtar/Breakout-v0", "selfplay.temperature_schedule=[[0, 1.0]]"]
    )
    assert config_warnings(sampled) == []
    assert config_warnings(load_config(None, ["game.name=tictactoe"])) == []
