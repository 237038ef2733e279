"""The `muzero` command line: every subcommand's help, one-line errors, a tiny `train --sync`."""

import subprocess
import sys

import pytest

from muzero.checkpoint import latest_checkpoint, load_checkpoint
from muzero.cli import main
from muzero.config import load_config
from tests.training.test_run import CONFIG
from tests.training.test_run import SMALL as TINY


def one_line_error(capsys: pytest.CaptureFixture[str]) -> str:
    """The error the command printed, checked to be a single `muzero: error:` line."""
    err = capsys.readouterr().err
    assert err.startswith("muzero: error: ") and err.count("\n") == 1, err
    return err


@pytest.mark.parametrize(
    ("command", "options"),
    [
        ("train", ["--run-dir", "--sync", "--resume", "--seed", "--set", "--offline"]),
        (
            "evaluate",
            [
                "--opponent",
                "--games",
                "--episodes",
                "--num-simulations",
                "--opponent-simulations",
                "--raw-policy",
                "--live-weights",
                "--seed",
                "--json",
            ],
        ),
        (
            "league",
            [
                "--anchors",
                "--games",
                "--max-checkpoints",
                "--num-simulations",
                "--sample-moves",
                "--seed",
                "--plot",
                "--json",
            ],
        ),
        ("play", ["--second", "--num-simulations", "--seed"]),
        ("replay", ["--game", "--follow", "--export", "--model", "--json"]),
        ("diagnose", ["--checkpoint", "--report", "--segments", "--live-weights", "--json"]),
        ("convert", ["--game"]),
    ],
)
def test_every_subcommand_help_exits_0_and_names_its_options(capsys, command, options):
    with pytest.raises(SystemExit) as exit_info:
        main([command, "--help"])
    assert exit_info.value.code == 0
    out = capsys.readouterr().out
    assert out.startswith(f"usage: muzero {command} ")
    missing = [option for option in options if option not in out]
    assert not missing


def test_help_lists_every_command_without_importing_torch():
    """Building every parser stays light: torch loads only when a command runs."""
    code = (
        "import sys\n"
        "from muzero.cli import main\n"
        "try:\n"
        "    main(['--help'])\n"
        "except SystemExit as e:\n"
        "    print('exit', e.code, 'torch' in sys.modules)\n"
    )
    result = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=60, check=True
    )
    assert result.stdout.splitlines()[-1] == "exit 0 False"
    for command in ("train", "evaluate", "league", "play", "replay", "diagnose", "convert"):
        assert f"\n    {command} " in result.stdout


@pytest.mark.parametrize(
    ("toml", "message"),
    [
        (
            "[search]\nnum_simulatons = 3\n",
            "unknown key 'search.num_simulatons'; did you mean 'search.num_simulations'?",
        ),
        ('[search]\nnum_simulations = "many"\n', "search.num_simulations = 'many' is not valid"),
        ("[search]\nnum_simulations = -1\n", "search.num_simulations = -1 is out of range"),
    ],
    ids=["unknown-key", "bad-type", "out-of-range"],
)
def test_config_errors_are_one_line_naming_the_key_and_the_file(tmp_path, capsys, toml, message):
    config = tmp_path / "bad.toml"
    config.write_text(toml)
    run_dir = tmp_path / "run"
    assert main(["train", str(config), "--run-dir", str(run_dir), "--sync"]) == 2
    assert one_line_error(capsys).startswith(f"muzero: error: {config}: {message}")
    assert not run_dir.exists()  # rejected before the run directory is made


def test_a_bad_set_override_names_the_key(tmp_path, capsys):
    argv = ["train", str(CONFIG), "--run-dir", str(tmp_path / "run"), "--set", "training.lr=1"]
    assert main(argv) == 2
    assert "'training.lr'" in one_line_error(capsys)


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["train", "--resume", "{missing}"], "{missing}: not a run directory (no config.toml)"),
        (["evaluate", "{missing}"], "{missing}: no such checkpoint file"),
        (["evaluate", "{missing}/checkpoint-00000001.pt"], "checkpoint-00000001.pt: no such"),
        (["league", "{missing}"], "{missing}: no checkpoints/ folder; is it a run directory?"),
        (["play", "{missing}"], "{missing}: no such checkpoint file"),
        (["diagnose", "{missing}"], "{missing}: no such run directory"),
        (["replay", "{missing}"], "{missing}: no such file or directory"),
    ],
    ids=["train", "evaluate", "evaluate-file", "league", "play", "diagnose", "replay"],
)
def test_a_missing_run_dir_or_checkpoint_is_a_one_line_error(tmp_path, capsys, argv, message):
    missing = str(tmp_path / "missing")
    assert main([a.format(missing=missing) for a in argv]) == 2
    assert message.format(missing=missing) in one_line_error(capsys)


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["train"], "missing CONFIG: e.g. `muzero train configs/tictactoe.toml`"),
        (["train", str(CONFIG), "--resume", "r"], "give either CONFIG or --resume RUN_DIR"),
    ],
    ids=["no-config", "config-and-resume"],
)
def test_train_needs_exactly_one_of_config_and_resume(capsys, argv, message):
    assert main(argv) == 2
    assert message in one_line_error(capsys)


def test_train_sync_runs_a_tiny_config_and_resumes_it(tmp_path, capsys):
    run_dir = tmp_path / "run"
    sets = [arg for item in [*TINY, "training.training_steps=5"] for arg in ("--set", item)]
    argv = ["train", str(CONFIG), "--run-dir", str(run_dir), "--sync", "--seed", "7", *sets]
    assert main(argv) == 0
    assert f"run directory: {run_dir}" in capsys.readouterr().err
    config = load_config(run_dir / "config.toml")
    assert config.seed == 7 and config.training.training_steps == 5
    assert load_checkpoint(latest_checkpoint(run_dir / "checkpoints"))["step"] == 5
    # The same directory again is refused: a run is continued with --resume, never overwritten.
    assert main(argv) == 2
    assert "already holds a run; use --resume" in one_line_error(capsys)
    resume = ["train", "--resume", str(run_dir), "--sync", "--set", "training.training_steps=8"]
    assert main(resume) == 0
    assert load_checkpoint(latest_checkpoint(run_dir / "checkpoints"))["step"] == 8
