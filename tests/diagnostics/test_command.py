"""`muzero diagnose`: the reports of a run directory, as text and as one JSON object."""

import argparse
import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

import games
from muzero.checkpoint import save_checkpoint
from muzero.config import load_config
from muzero.diagnostics.command import add_arguments, run
from muzero.diagnostics.one_step import one_step_q
from muzero.diagnostics.q_spread import q_spread
from muzero.environment import build_network
from muzero.evaluation.agent import load_agent
from muzero.replay.records import GameRecord
from tests.replay.fixtures import X_WINS, tictactoe_game, write_run

CONFIGS = Path(__file__).parents[2] / "configs"


def diagnose(*argv: str) -> int:
    parser = argparse.ArgumentParser()
    add_arguments(parser)
    return run(parser.parse_args([str(a) for a in argv]))


def checkpoint(run_dir: Path, config_name: str, *overrides: str) -> Path:
    config = load_config(CONFIGS / config_name, ["network.hidden_size=8", *overrides])
    network, probe = build_network(config)
    return save_checkpoint(
        run_dir / "checkpoints", network, None, 7, config, probe.observation_shape,
        probe.num_actions,
    )  # fmt: skip


def tictactoe_run(root: Path) -> Path:
    # x wins in 5 plies; f's stored value is the realised return z = [1, -1, 1, -1, 1] exactly.
    record = dataclasses.replace(
        tictactoe_game(X_WINS, "g0"), network_values=np.array([1, -1, 1, -1, 1], np.float32)
    )
    run_dir = write_run(root / "run", [record])
    checkpoint(run_dir, "tictactoe.toml")
    return run_dir


def test_a_tictactoe_run_gets_value_bias_and_q_spread(tmp_path, capsys):
    run_dir = tictactoe_run(tmp_path)
    assert diagnose(run_dir, "--json") == 0
    out = json.loads(capsys.readouterr().out)
    assert (out["game"], out["step"], out["segments"], out["records"]) == ("tictactoe", 7, 1, 1)
    bias = out["reports"]["value-bias"]
    assert bias["steps"] == 5 and bias["return_mean"] == pytest.approx(0.2)
    assert bias["network_bias"] == 0.0 and bias["network_corr"] == pytest.approx(1.0)
    # Stored search values 0.25 (t % 4) - 0.5 = [-0.5, -0.25, 0, 0.25, -0.5] against z.
    assert bias["search_bias"] == pytest.approx(-0.4)
    # The spread of the five stored positions, as the checkpoint's network gives it.
    record = tictactoe_game(X_WINS, "g0")
    agent = load_agent(run_dir)
    logits, q = one_step_q(agent.network, record.observations, 1.0, two_player=True)
    want = q_spread(q, logits, record.policy_targets, record.legal_masks)
    spread = out["reports"]["q-spread"]
    assert {k: spread[k] for k in want} == pytest.approx(want)
    assert len(spread["q_mean_by_action"]) == 9
    assert out["skipped"] == {
        "fatal-actions": "tictactoe: only MinAtar games can be stepped in copies"
    }

    assert diagnose(run_dir, "--report", "value-bias") == 0
    text = capsys.readouterr().out.splitlines()
    assert text[:2] == [
        f"{run_dir}: tictactoe, checkpoint-00000007.pt (step 7)",
        "  game records 1 from the last 1 segment files",
    ]
    assert text[2] == "value bias: terminated records 1, steps 5, mean return 0.200"
    assert len(text) == 5  # only the report asked for, without notes of the others


def test_a_run_without_a_checkpoint_is_one_line(tmp_path, capsys):
    run_dir = write_run(tmp_path / "run", [tictactoe_game(X_WINS, "g0")])
    assert diagnose(run_dir) == 2
    err = capsys.readouterr().err
    assert err == (
        f"muzero: error: {run_dir}: no checkpoint in {run_dir / 'checkpoints'} "
        "(name one with --checkpoint)\n"
    )
    assert diagnose(tmp_path / "nothing") == 2
    assert (
        capsys.readouterr().err == f"muzero: error: {tmp_path / 'nothing'}: no such run directory\n"
    )


def test_a_checkpoint_of_another_game_is_one_line(tmp_path, capsys):
    run_dir = tictactoe_run(tmp_path)
    other = checkpoint(tmp_path / "c4", "connect_four.toml")
    assert diagnose(run_dir, "--checkpoint", other) == 2
    assert capsys.readouterr().err == (
        f"muzero: error: {run_dir}: its replay holds tictactoe games, but "
        "checkpoint-00000007.pt is a connect_four checkpoint\n"
    )


def test_a_run_whose_reports_cannot_run_is_an_error(tmp_path, capsys):
    run_dir = tictactoe_run(tmp_path)
    for segment in (run_dir / "replay").iterdir():
        segment.unlink()
    assert diagnose(run_dir, "--report", "value-bias", "--report", "fatal-actions") == 2
    captured = capsys.readouterr()
    assert (
        "value-bias: skipped (no game records in the last 3 finished segment files" in captured.out
    )
    assert captured.err.startswith("muzero: error: no report could run (value-bias: no game")


def random_episode(game_name: str, seed: int) -> GameRecord:
    """One terminated episode of uniformly random moves, with made-up stored values."""
    game = games.make(game_name, 1, seed=seed)
    rng = np.random.default_rng(seed)
    frames, actions, rewards = [], [], []
    while not game.is_over()[0]:
        frames.append(game.observation()[0])
        actions.append(int(rng.integers(game.num_actions)))
        rewards.append(game.step(np.array(actions[-1:]))[0][0])
    n, a = len(actions), game.num_actions
    return GameRecord(
        observations=np.array(frames),
        actions=np.array(actions, np.int64),
        rewards=np.array(rewards, np.float32),
        to_play=np.zeros(n, np.int8),
        legal_masks=np.ones((n, a), bool),
        root_values=np.zeros(n, np.float32),
        policy_targets=np.full((n, a), 1 / a, np.float32),
        game_id=f"e{seed}",
        game=game_name,
        terminated=True,
        network_values=np.full(n, 0.5, np.float32),
    )


def test_a_minatar_run_with_frame_stacks_gets_all_three_reports(tmp_path, capsys):
    records = [random_episode("MinAtar/Breakout-v0", seed) for seed in range(2)]
    run_dir = write_run(tmp_path / "run", records)
    checkpoint(run_dir, "minatar_breakout.toml", "network.channels=4", "game.stack_frames=2")
    assert diagnose(run_dir, "--episodes", "1", "--json") == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out["reports"]) == {"value-bias", "q-spread", "fatal-actions"}
    steps = sum(r.length for r in records)
    assert out["reports"]["value-bias"]["steps"] == steps
    assert out["reports"]["value-bias"]["network_mean"] == pytest.approx(0.5)
    assert out["reports"]["q-spread"]["positions"] == steps
    fatal = out["reports"]["fatal-actions"]
    assert fatal["episodes"] == 1 and fatal["steps"] > 0 and len(fatal["q_mean_by_outcome"]) == 3
    assert diagnose(run_dir, "--episodes", "1", "--report", "fatal-actions", "--act", "search") == 0
    text = capsys.readouterr().out.splitlines()
    assert text[2].startswith("fatal actions, acting by search: episodes 1, mean return ")
