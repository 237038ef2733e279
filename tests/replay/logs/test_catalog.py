"""Reading a log: a file, a run or its replay/ folder; bad, cut and newer files as one line."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from muzero.cli import main
from muzero.replay.logs.catalog import open_logs
from muzero.replay.store import GameWriter
from muzero.replay.store import writer as store_writer
from tests.replay.fixtures import CONFIG_TOML, three_games, write_run
from tests.replay.logs.helpers import cli_error


def test_open_logs_accepts_a_file_a_run_and_its_replay_folder(run: Path) -> None:
    (segment,) = (run / "replay").glob("*.mcap")
    for path in (run, run / "replay", segment):
        catalog = open_logs(path)
        assert [e.record.game_id for e in catalog.entries] == ["a0-0", "a0-1", "a0-2"]
        assert catalog.warnings == []
        assert catalog.metadata["config"] == CONFIG_TOML
        assert all(e.path == str(segment) for e in catalog.entries)


def test_not_an_mcap_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "notes.mcap"
    path.write_text("these are not the games you are looking for\n")
    assert cli_error(capsys, str(path)) == f"{path}: not an MCAP file (no MCAP magic)"
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    assert cli_error(capsys, str(empty)) == f"{empty}: empty file"
    missing = tmp_path / "nope"
    assert cli_error(capsys, str(missing)) == f"{missing}: no such file or directory"
    (tmp_path / "bare").mkdir()
    assert "no replay segments" in cli_error(capsys, str(tmp_path / "bare"))


def test_a_bad_file_in_a_folder_is_a_warning(run: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = run / "replay" / "zz-000000.mcap"
    bad.write_text("junk")
    assert main(["replay", str(run)]) == 0
    out, err = capsys.readouterr()
    assert err.splitlines()[0] == f"warning: {bad}: not an MCAP file (no MCAP magic)"
    assert len(out.splitlines()) == 4


def test_truncated_file_reads_to_its_last_complete_game(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    src = tmp_path / "src"
    src.mkdir()
    writer = GameWriter(src, "a0", {})
    ends = []
    for record in three_games():
        writer.write(record)
        ends.append(os.path.getsize(writer.path))
    data = Path(writer.path).read_bytes()
    path = tmp_path / "cut.mcap"
    path.write_bytes(data[: ends[1] + 10])  # cut 10 bytes into the third game
    assert main(["replay", str(path)]) == 0
    out, err = capsys.readouterr()
    assert err.splitlines() == [
        f"warning: {path}: truncated after game 'a0-1'; recovered 2 complete games "
        f"(truncated inside the record at byte {ends[1]} of {ends[1] + 10})",
        "2 of 2 games",
    ]
    assert [line.split()[0] for line in out.splitlines()[1:]] == ["a0-0", "a0-1"]


def test_unknown_record_version(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    summary = store_writer.game_summary

    def newer(record, blocks):
        return {**summary(record, blocks), "format_version": 7}

    monkeypatch.setattr(store_writer, "game_summary", newer)
    run = write_run(tmp_path / "run", three_games()[:1])
    monkeypatch.undo()
    (path,) = (run / "replay").glob("*.mcap")
    assert cli_error(capsys, str(run)) == (
        f"{path}: game 'a0-0' skipped: record format version 7 is newer than this muzero "
        "reads (1); upgrade muzero"
    )
    monkeypatch.setattr(store_writer, "FORMAT_VERSION", 3)
    run = write_run(tmp_path / "run3", three_games()[:1])
    monkeypatch.undo()
    (path,) = (run / "replay").glob("*.mcap")
    assert cli_error(capsys, str(path)) == (
        f"{path}: store format version 3 is newer than this muzero reads (1); upgrade muzero"
    )


def test_game_id_not_there(run: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert cli_error(capsys, str(run), "--game", "a0-9") == (
        f"{run}: no game 'a0-9' among 3 games; did you mean a0-2, a0-1, a0-0?"
    )
    assert (
        cli_error(capsys, str(run), "--game", "zzz")
        == f"{run}: no game 'zzz' among 3 games; e.g. a0-2"
    )
