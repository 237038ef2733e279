"""The table of a log's games: columns, filters, the command's table and JSON."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from muzero.cli import main
from muzero.replay.logs.catalog import open_logs
from muzero.replay.logs.listing import filter_entries, format_table, parse_outcome
from tests.replay.logs.helpers import date_text


def test_table_lists_id_file_length_result_checkpoint_date(run: Path) -> None:
    table = format_table(open_logs(run).entries)
    d = [date_text(1_700_000_000.0 + i) for i in range(3)]
    assert table.splitlines() == [
        "id    file            length  result  checkpoint  date",
        f"a0-0  a0-000000.mcap       5  x won          100  {d[0]}",
        f"a0-1  a0-000000.mcap       6  o won          200  {d[1]}",
        f"a0-2  a0-000000.mcap       9  draw           300  {d[2]}",
    ]


def test_filters(run: Path) -> None:
    entries = open_logs(run).entries

    def ids(**kwargs) -> list[str]:
        return [e.record.game_id for e in filter_entries(entries, **kwargs)]

    assert ids(min_length=6) == ["a0-1", "a0-2"]
    assert ids(outcome="win") == ["a0-0"]
    assert ids(outcome="loss") == ["a0-1"]
    assert ids(outcome="draw") == ["a0-2"]
    assert ids(outcome=">=0") == ["a0-0", "a0-2"]
    assert ids(outcome="< 0") == ["a0-1"]
    assert ids(last=2) == ["a0-1", "a0-2"]
    assert ids(last=0) == []
    assert ids(pattern="a0-[01]") == ["a0-0", "a0-1"]
    assert ids(min_length=6, outcome="draw", last=5) == ["a0-2"]
    with pytest.raises(ValueError, match="use win, loss, draw"):
        parse_outcome("big")


def test_cli_listing_table_and_json(run: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["replay", str(run), "--min-length", "6"]) == 0
    out, err = capsys.readouterr()
    assert [line.split()[0] for line in out.splitlines()] == ["id", "a0-1", "a0-2"]
    assert err == "2 of 3 games\n"
    assert main(["replay", str(run), "--json", "--outcome", "win"]) == 0
    (row,) = json.loads(capsys.readouterr().out)
    assert row["game_id"] == "a0-0" and row["length"] == 5 and row["outcome"] == 1.0
    assert row["checkpoint_step"] == 100 and row["file"] == "a0-000000.mcap"
    assert main(["replay", str(run), "--game", "*-2"]) == 0  # a pattern filters the table
    assert capsys.readouterr().out.splitlines()[1].startswith("a0-2 ")
