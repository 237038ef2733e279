"""Offline training (MuZero Unplugged, FIDELITY 5.4): `muzero train --offline STORE` trains on the
given stores alone, names the files it cannot use, resumes, and mixes in self-play by
`replay.offline_fraction`; the cosine learning rate and the Unplugged optimiser."""

import dataclasses
import json
import math
import os
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

import muzero.training.actors
import muzero.training.run
from muzero.checkpoint import latest_checkpoint, load_checkpoint
from muzero.cli import main
from muzero.config import ConfigError, ReplayConfig, TrainingConfig, load_config
from muzero.replay.buffer import ReplayBuffer
from muzero.replay.records import GameRecord
from muzero.replay.store import GameWriter, load_directory
from muzero.training.learner import learning_rate, make_optimizer
from muzero.training.offline import MixedBuffer, concatenate_batches, offline_count
from muzero.training.run import run_training
from tests.replay.fixtures import DRAW, O_WINS, X_WINS, tictactoe_game
from tests.training.test_run import CONFIG, SMALL, read_metrics

ROOT = Path(__file__).parents[2]
OFFLINE = [*SMALL, "replay.reanalyse_fraction=1.0"]


def write_store(directory: Path, actor: str, games: list[GameRecord]) -> Path:
    """One finished segment of `games` in `directory`, a chunk each; its path."""
    directory.mkdir(parents=True, exist_ok=True)
    with GameWriter(directory, actor, {"game": "tictactoe"}) as writer:
        for game in games:
            writer.write(game)
    (path,) = writer.finished_paths
    return Path(path)


def games_named(prefix: str, count: int) -> list[GameRecord]:
    """`count` legal tic-tac-toe games with ids prefix-0, prefix-1, ..."""
    moves = [X_WINS, O_WINS, DRAW]
    return [tictactoe_game(moves[i % 3], f"{prefix}-{i}") for i in range(count)]


def forbid_actors(monkeypatch: pytest.MonkeyPatch) -> None:
    """Every way a run starts self-play raises from now on, and importing the Ray backend fails."""

    def refuse(*args, **kwargs):
        raise AssertionError("an offline run started an actor")

    monkeypatch.setattr(muzero.training.run, "start_actor", refuse)
    monkeypatch.setattr(muzero.training.run, "start_actor_processes", refuse)
    monkeypatch.setattr(muzero.training.actors, "start_actor_processes", refuse)
    monkeypatch.setattr(muzero.training.actors, "actor_main", refuse)
    monkeypatch.setitem(sys.modules, "muzero.distributed.ray_backend", None)


@pytest.fixture
def no_actors(monkeypatch):
    """The test fails where a run starts an actor or Ray."""
    forbid_actors(monkeypatch)


def test_offline_run_reads_only_the_given_stores_and_starts_no_actor(tmp_path, no_actors):
    given = write_store(tmp_path / "data", "a", games_named("given", 6))
    write_store(tmp_path / "data", "b", games_named("other", 4))  # beside it, not given
    config = load_config(CONFIG, [*OFFLINE, "training.training_steps=25"])
    trainer = run_training(config, tmp_path / "run", offline=[given])
    assert trainer.learner.step == 25
    assert trainer.buffer.num_games == 6 and trainer.games_seen == 6
    links = sorted((tmp_path / "run" / "replay").iterdir())
    assert [os.readlink(p) for p in links] == [str(given)]
    ids = {r.game_id for r in load_directory(tmp_path / "run" / "replay")[0]}
    assert ids == {f"given-{i}" for i in range(6)}
    assert load_checkpoint(latest_checkpoint(tmp_path / "run" / "checkpoints"))["step"] == 25
    assert [m["step"] for m in read_metrics(tmp_path / "run") if "loss" in m][-1] == 25
    manifest = json.loads((tmp_path / "run" / "offline.json").read_text())
    assert manifest["stores"] == [str(given)] and manifest["files"][0]["games"] == 6


def test_damaged_files_are_named_and_the_rest_used(tmp_path, capsys, no_actors):
    data = tmp_path / "data"
    write_store(data, "good", games_named("good", 5))
    cut = write_store(data, "cut", games_named("cut", 20))
    whole = cut.read_bytes()
    cut.write_bytes(whole[: len(whole) // 2])  # keeps the games of its complete chunks
    (data / "junk-000000.mcap").write_bytes(b"not a store at all")
    foreign = tictactoe_game(X_WINS, "foreign-0")
    foreign.game = "connect_four"
    write_store(data, "foreign", [foreign])
    narrow = tictactoe_game(X_WINS, "narrow-0")
    narrow.game = ""
    narrow.observations = narrow.observations[:, :1]
    write_store(data, "narrow", [narrow])
    wide = tictactoe_game(X_WINS, "wide-0")
    wide.observations = wide.observations.astype(np.float32)
    write_store(data, "wide", [wide])
    (tmp_path / "run_dir_store" / "replay").mkdir(parents=True)
    config = load_config(CONFIG, [*OFFLINE, "training.training_steps=2"])
    trainer = run_training(
        config, tmp_path / "run", offline=[data, tmp_path / "missing", tmp_path / "run_dir_store"]
    )
    err = capsys.readouterr().err.splitlines()

    def line(fragment: str) -> str:
        (found,) = [w for w in err if fragment in w]
        return found

    assert "not an MCAP file" in line("junk-000000.mcap")
    assert "holds games of connect_four, not tictactoe; skipped" in line("foreign-000000.mcap")
    assert "observations of shape [1, 3, 3] and 9 actions; tictactoe has [2, 3, 3]" in line(
        "narrow-000000.mcap"
    )
    assert "observations of dtype float32, not int8; skipped" in line("wide-000000.mcap")
    assert "truncated" in line("cut-000000.mcap") and "recovered" in line("cut-000000.mcap")
    assert "no such file or directory" in line("missing")
    assert "no replay segments" in line("run_dir_store")
    recovered = trainer.buffer.num_games - 5
    assert 0 < recovered < 20
    linked = sorted(p.name for p in (tmp_path / "run" / "replay").iterdir())
    assert linked == ["dataset-0000-cut-000000.mcap", "dataset-0001-good-000000.mcap"]


def test_no_usable_file_is_an_error_naming_the_paths(tmp_path):
    (tmp_path / "junk.mcap").write_bytes(b"junk")
    foreign = tictactoe_game(X_WINS, "foreign-0")
    foreign.game = "CartPole-v1"
    other = write_store(tmp_path / "other", "a", [foreign])
    config = load_config(CONFIG, OFFLINE)
    with pytest.raises(ConfigError) as error:
        run_training(config, tmp_path / "run", offline=[tmp_path / "junk.mcap", other])
    message = str(error.value)
    assert message.startswith(f"no usable offline data in {tmp_path / 'junk.mcap'}, {other}: ")
    assert "junk.mcap: not an MCAP file" in message
    assert "holds games of CartPole-v1, not tictactoe" in message
    assert not (tmp_path / "run").exists()


def test_offline_run_resumes_on_its_dataset_and_needs_it(tmp_path, capsys, no_actors):
    source = write_store(tmp_path / "data", "a", games_named("g", 4))
    config = load_config(CONFIG, [*OFFLINE, "training.training_steps=10"])
    run_training(config, tmp_path / "run", offline=[source])
    resumed = run_training(None, resume=tmp_path / "run", overrides=["training.training_steps=20"])
    assert resumed.learner.step == 20 and resumed.buffer.num_games == 4
    assert "resumed" in capsys.readouterr().err
    with pytest.raises(ConfigError, match="this run trains offline only"):
        run_training(None, resume=tmp_path / "run", overrides=["replay.offline_fraction=0.5"])
    with pytest.raises(ConfigError, match="resumes with --resume RUN_DIR alone"):
        run_training(None, resume=tmp_path / "run", offline=[source])
    source.unlink()
    with pytest.raises(ConfigError, match="no file of its offline dataset is left"):
        run_training(None, resume=tmp_path / "run", overrides=["training.training_steps=30"])


def test_offline_settings_that_do_not_fit_are_errors(tmp_path):
    source = write_store(tmp_path / "data", "a", games_named("g", 2))
    with pytest.raises(ConfigError, match="give one with --offline STORE"):
        run_training(load_config(CONFIG, ["replay.offline_fraction=0.5"]), tmp_path / "a")
    with pytest.raises(ConfigError, match="takes no --backend ray"):
        run_training(load_config(CONFIG, OFFLINE), tmp_path / "b", offline=[source], backend="ray")
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()


@pytest.mark.parametrize(
    ("in_file", "overrides", "expected"),
    [
        ("", [], 1.0),
        ("", ["replay.reanalyse_fraction=0.25"], 0.25),
        ("reanalyse_fraction = 0.5", [], 0.5),
        ("reanalyse_fraction = 0.0", [], 0.0),
    ],
)
def test_cli_offline_reanalyses_everything_unless_the_config_says(
    tmp_path, no_actors, in_file, overrides, expected
):
    source = write_store(tmp_path / "data", "a", games_named("g", 2))
    config = tmp_path / "tictactoe.toml"
    text = CONFIG.read_text()
    if in_file:
        assert "\n[replay]\n" in text
        text = text.replace("\n[replay]\n", f"\n[replay]\n{in_file}\n")
    config.write_text(text)
    args = ["train", str(config), "--offline", str(source), "--run-dir", str(tmp_path / "run")]
    for item in [*SMALL, "training.training_steps=2", *overrides]:
        args += ["--set", item]
    assert main(args) == 0
    assert load_config(tmp_path / "run" / "config.toml").replay.reanalyse_fraction == expected


def test_offline_learner_lowers_the_loss_on_an_online_runs_store(tmp_path, monkeypatch):
    """A short online run writes the store; 300 offline steps, every sample reanalysed, lower
    the loss and write their checkpoints."""
    online = tmp_path / "online"
    run_training(load_config(CONFIG, [*SMALL, "training.training_steps=40"]), online, sync=True)
    forbid_actors(monkeypatch)
    config = load_config(CONFIG, [*OFFLINE, "training.training_steps=300"])
    trainer = run_training(config, tmp_path / "offline", offline=[online])
    assert trainer.learner.step == 300
    losses = [m["loss"] for m in read_metrics(tmp_path / "offline") if "loss" in m]
    assert len(losses) >= 300
    assert np.mean(losses[-30:]) < 0.8 * np.mean(losses[:30])
    steps = sorted(p.name for p in (tmp_path / "offline" / "checkpoints").glob("checkpoint-*"))
    assert len(steps) == 300 // 20  # every checkpoint_interval


def test_mixed_run_keeps_the_dataset_beside_fresh_self_play(tmp_path):
    source = write_store(tmp_path / "data", "a", games_named("g", 6))
    config = load_config(
        CONFIG, [*OFFLINE, "replay.offline_fraction=0.5", "training.training_steps=20"]
    )
    trainer = run_training(config, tmp_path / "run", sync=True, offline=[source])
    assert trainer.learner.step == 20
    assert isinstance(trainer.buffer, MixedBuffer) and trainer.buffer.dataset.num_games == 6
    assert trainer.games_seen == trainer.buffer.fresh.num_games > 0
    assert [p.name for p in (tmp_path / "run" / "offline").iterdir()] == [
        "dataset-0000-a-000000.mcap"
    ]
    fresh = load_directory(tmp_path / "run" / "replay")[0]
    assert len(fresh) == trainer.games_seen and not any(r.game_id.startswith("g-") for r in fresh)


def marked_buffer(mark: float, games: int, config: ReplayConfig) -> ReplayBuffer:
    """A buffer of single-player games whose observations and rewards all equal `mark`."""
    buffer = ReplayBuffer(config, (1,), np.float32, 3, 1.0, False)
    for g in range(games):
        length = 4 + g % 5
        buffer.add(
            GameRecord(
                observations=np.full((length, 1), mark, np.float32),
                actions=np.zeros(length, np.int64),
                rewards=np.full(length, mark, np.float32),
                to_play=np.zeros(length, np.int8),
                legal_masks=np.ones((length, 3), bool),
                root_values=np.zeros(length, np.float32),
                policy_targets=np.full((length, 3), 1 / 3, np.float32),
            )
        )
    return buffer


def test_offline_count_rounds_to_random_with_the_exact_mean():
    rng = np.random.default_rng(0)
    counts = np.array([offline_count(50, 0.37, rng) for _ in range(4000)])
    assert set(counts.tolist()) == {18, 19}
    # f * B = 18.5: a fair coin between 18 and 19, std 0.5 / sqrt(4000) = 0.008 for the mean.
    assert abs(counts.mean() - 18.5) < 0.04
    assert offline_count(50, 1.0, rng) == 50 and offline_count(50, 0.0, rng) == 0


def test_mixed_batches_meet_the_offline_fraction():
    config = ReplayConfig()
    mixed = MixedBuffer(marked_buffer(-1.0, 10, config), marked_buffer(1.0, 10, config), 0.3)
    rng = np.random.default_rng(1)
    shares = []
    for _ in range(300):
        batch = mixed.sample(32, 3, rng, reanalyse_fraction=0.5)
        from_dataset = batch.observation[:, 0] < 0
        shares.append(from_dataset.mean())
        # The dataset's rows come first, with their own targets (negative returns).
        count = int(from_dataset.sum())
        assert count in (9, 10) and from_dataset[:count].all()
        assert np.all(batch.target_value[:count, 0] < batch.target_value[count:, 0].min())
        # Reanalyse rows index the whole batch: their observations are those rows'.
        rows = batch.reanalyse_index
        assert np.array_equal(batch.reanalyse_observation[:, 0, 0], batch.observation[rows, 0])
    # 0.3 * 32 = 9.6 per batch; the share over 300 batches is 0.3 within its sampling error.
    assert abs(np.mean(shares) - 0.3) < 4 * math.sqrt(0.24 / 300) / 32


def test_mixed_priorities_go_to_the_buffer_that_holds_each_position():
    config = ReplayConfig(prioritized=True, priority_source="learner")
    dataset, fresh = marked_buffer(-1.0, 3, config), marked_buffer(1.0, 3, config)
    mixed = MixedBuffer(dataset, fresh, 0.5)
    batch = mixed.sample(8, 2, np.random.default_rng(2))
    mixed.update_priorities(batch.index, np.full(8, 7.0))
    old = batch.index < len(dataset)
    assert old.sum() == 4
    assert np.allclose(dataset._priority.view[batch.index[old]], 7.0 + 1e-6)
    assert np.allclose(fresh._priority.view[batch.index[~old] - len(dataset)], 7.0 + 1e-6)


def test_concatenated_batches_keep_every_row_in_order():
    buffer = marked_buffer(2.0, 4, ReplayConfig())
    a = buffer.sample(3, 2, np.random.default_rng(3), reanalyse_fraction=1.0)
    b = buffer.sample(2, 2, np.random.default_rng(4), reanalyse_fraction=1.0)
    both = concatenate_batches([a, b])
    assert np.array_equal(both.index, np.concatenate([a.index, b.index]))
    assert both.reanalyse_index.tolist() == [0, 1, 2, 3, 4]
    assert both.next_observation is None and both.target_policy.shape == (5, 3, 3)


def test_cosine_learning_rate_golden_values():
    """lr(t) = 1e-4 * (1 + cos(pi t / 1000)) / 2: MuZero Unplugged's schedule over the run."""
    config = TrainingConfig(learning_rate=1e-4, lr_schedule="cosine", training_steps=1000)
    golden = {0: 1e-4, 250: 8.535533905932737e-05, 500: 5e-05, 750: 1.4644660940672627e-05}
    for step, lr in golden.items():
        assert learning_rate(step, config) == pytest.approx(lr, rel=1e-12)
    assert learning_rate(1000, config) == learning_rate(5000, config) == 0.0
    warm = dataclasses.replace(config, lr_warmup_steps=100)
    assert learning_rate(49, warm) == pytest.approx(0.5 * learning_rate(49, config), rel=1e-12)
    # The default schedule is unchanged: exponential, here constant.
    assert learning_rate(500, TrainingConfig(learning_rate=1e-4)) == 1e-4


def test_unplugged_cartpole_config_is_the_unplugged_optimiser():
    """Decoupled weight decay whose per-step shrink is lr(t) * 1.0 * theta (FIDELITY 5.4): with
    no loss gradient, one AdamW step scales each matrix by 1 - lr(0) * 1.0, Adam's eps 1e-8."""
    config = load_config(ROOT / "configs" / "unplugged_cartpole.toml")
    t = config.training
    assert (t.optimizer, t.weight_decay, t.lr_schedule) == ("adamw", 1.0, "cosine")
    assert config.replay.td_steps == 5 and t.num_unroll_steps == 5
    layer = torch.nn.Linear(3, 2)
    before = layer.weight.detach().clone()
    optimizer = make_optimizer(layer, t)
    assert optimizer.defaults["eps"] == 1e-8
    layer.weight.grad = torch.zeros_like(layer.weight)
    layer.bias.grad = torch.zeros_like(layer.bias)
    for group in optimizer.param_groups:
        group["lr"] = learning_rate(0, t)
    optimizer.step()
    assert torch.allclose(layer.weight, before * (1 - t.learning_rate * 1.0), rtol=0, atol=1e-9)
