"""Following a running run: new games only, a timeout, the command's --follow."""

from __future__ import annotations

from pathlib import Path

import pytest

from muzero.cli import main
from muzero.replay.logs.follow import follow
from muzero.replay.store import GameWriter, StoreError
from tests.replay.fixtures import X_WINS, tictactoe_game
from tests.replay.logs.helpers import Out, date_text


def test_follow_prints_new_games_only(run: Path) -> None:
    out, err = Out(), Out()
    new = [tictactoe_game(X_WINS, f"b0-{i}", 1_700_000_100.0 + i) for i in range(3)]

    def sleep(_: float) -> None:
        # A second actor finishes one game between polls.
        with GameWriter(run / "replay", "b0", {}) as writer:
            writer.write(new.pop(0))

    printed = follow(run, out, err, poll_seconds=0.0, max_games=2, sleep=sleep, show_existing=1)
    assert printed == 2
    lines = out.text.splitlines()
    assert lines[0].startswith(date_text(1_700_000_002.0) + "  a0-2  9 steps  draw")
    assert lines[1] == f"3 games in {run / 'replay'}; following new ones (Ctrl-C stops)"
    assert [line.split()[2] for line in lines[2:]] == ["b0-0", "b0-1"]
    assert lines[2].endswith("(b0-000000.mcap)")


def test_follow_stops_at_its_timeout(run: Path) -> None:
    now = [0.0]

    def sleep(seconds: float) -> None:
        now[0] += seconds

    out = Out()
    printed = follow(run, out, Out(), poll_seconds=1.0, timeout=3.0, sleep=sleep,
                     clock=lambda: now[0])  # fmt: skip
    assert printed == 0 and now[0] == 3.0
    with pytest.raises(StoreError, match="needs a run directory"):
        follow(next((run / "replay").glob("*.mcap")), out)


def test_cli_follow(run: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["replay", str(run), "--follow", "--timeout", "0", "--poll", "0"]) == 0
    assert "3 games in" in capsys.readouterr().out
