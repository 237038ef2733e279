"""`muzero replay`'s options and their checks, through the command line and `command.run`."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import pytest

from muzero.replay.logs import command
from tests.replay.logs.helpers import cli_error


def _args(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="muzero replay")
    command.add_arguments(parser)
    return parser.parse_args(list(argv))


def test_bad_options(run: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert "use win, loss, draw" in cli_error(capsys, str(run), "--outcome", "great")
    assert "must end in .gif or .mcap" in cli_error(
        capsys, str(run), "--game", "a0-0", "--export", "x.txt"
    )
    assert "unroll at least 1 step" in cli_error(
        capsys, str(run), "--game", "a0-0", "--depth", "0", "--model", "x"
    )


def test_run_lists_and_shows_games_without_the_command_line(
    run: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """`command.run` on parsed options is the whole command: table, JSON, a game's frames."""
    assert command.run(_args(str(run), "--json", "--last", "2")) == 0
    rows = json.loads(capsys.readouterr().out)
    assert [(r["game_id"], r["length"], r["result"]) for r in rows] == [
        ("a0-1", 6, "o won"),
        ("a0-2", 9, "draw"),
    ]
    assert command.run(_args(str(run), "--outcome", "draw")) == 0
    out, err = capsys.readouterr()
    assert [line.split()[:4] for line in out.splitlines()] == [
        ["id", "file", "length", "result"],
        ["a0-2", "a0-000000.mcap", "9", "draw"],
    ]
    assert err == "1 of 3 games\n"
    assert command.run(_args(str(run), "--game", "a0-0")) == 0
    out = capsys.readouterr().out
    assert out.count("game a0-0 (tictactoe)") == 6  # five steps and the end, not a terminal
    assert out.rstrip().endswith("result: x won")


def test_run_reports_bad_input_in_one_line(
    run: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    missing = tmp_path / "nope"
    assert command.run(_args(str(missing))) == 2
    assert capsys.readouterr().err == f"muzero: error: {missing}: no such file or directory\n"
    assert command.run(_args(str(run), "--game", "a0-0", "--depth", "0")) == 2
    assert capsys.readouterr().err == "muzero: error: --depth 0: unroll at least 1 step\n"
    assert command.run(_args(str(run), "--game", "zzz")) == 2
    assert capsys.readouterr().err == (
        f"muzero: error: {run}: no game 'zzz' among 3 games; e.g. a0-2\n"
    )
