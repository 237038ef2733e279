"""The replay viewer: listing and filters, frames, stepping by keys, export, follow, bad input."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from muzero.cli import main
from muzero.replay import store
from muzero.replay.store import GameWriter, StoreError, read_games
from muzero.replay.viewer import (
    GameView,
    ModelNumbers,
    Stepper,
    decode_keys,
    filter_entries,
    follow,
    format_table,
    open_logs,
    parse_outcome,
    play,
    realised_returns,
    render_step,
    step_through,
    terminal_keys,
)
from tests.replay.fixtures import CONFIG_TOML, X_WINS, three_games, tictactoe_game, write_run


@pytest.fixture
def run(tmp_path: Path) -> Path:
    return write_run(tmp_path / "run", three_games())


def _date(created: float) -> str:
    from datetime import datetime

    return datetime.fromtimestamp(created).strftime("%Y-%m-%d %H:%M:%S")


# --------------------------------------------------------------------------------------------
# Listing


def test_open_logs_accepts_a_file_a_run_and_its_replay_folder(run: Path) -> None:
    (segment,) = (run / "replay").glob("*.mcap")
    for path in (run, run / "replay", segment):
        catalog = open_logs(path)
        assert [e.record.game_id for e in catalog.entries] == ["a0-0", "a0-1", "a0-2"]
        assert catalog.warnings == []
        assert catalog.metadata["config"] == CONFIG_TOML
        assert all(e.path == str(segment) for e in catalog.entries)


def test_table_lists_id_file_length_result_checkpoint_date(run: Path) -> None:
    table = format_table(open_logs(run).entries)
    d = [_date(1_700_000_000.0 + i) for i in range(3)]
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


# --------------------------------------------------------------------------------------------
# Frames and stepping


def test_returns_are_from_the_mover_and_discounted() -> None:
    record = tictactoe_game(X_WINS, "g")  # x (player 0) wins with the 5th move
    np.testing.assert_allclose(realised_returns(record), [1, -1, 1, -1, 1])
    np.testing.assert_allclose(realised_returns(record, 0.5), [0.0625, -0.125, 0.25, -0.5, 1])
    single = tictactoe_game(X_WINS, "s")
    single.game = "cartpole"
    single.to_play[:] = 0
    single.rewards[:] = [1, 0, 2, 0, 0]
    np.testing.assert_allclose(realised_returns(single, 0.9), [2.62, 1.8, 2, 0, 0], rtol=1e-6)
    # n-step: z_0 = u_1 + 0.9 nu_1, nu_1 = -0.25.
    assert realised_returns(single, 0.9, td_steps=1)[0] == pytest.approx(1 - 0.9 * 0.25)


def test_render_step_golden() -> None:
    view = GameView.build(tictactoe_game(X_WINS, "a0-0", checkpoint_step=100))
    assert view.frame(1) == "\n".join(
        [
            "game a0-0 (tictactoe)   step 1/5   o to move   ckpt 100",
            "x . .",
            ". . .",
            ". . .",
            "o to play",
            "action 3",
            "value   search -0.250   return -1.000",
            "reward  real   +0.000",
            "visits  over 8 legal actions (entropy 1.67 nats)",
            *(f"  {a} ##                       0.071" for a in (1, 2)),
            "  3 ############             0.500 <",
            *(f"  {a} ##                       0.071" for a in (4, 5, 6, 7, 8)),
        ]
    ).replace("#", "\u2588")
    assert view.frame(5).splitlines() == [
        "game a0-0 (tictactoe)   end (5 steps)   ckpt 100",
        "x o .",
        "x o .",
        "x . .",
        "x won",
        "result: x won",
    ]


def test_render_step_with_model_top_actions_and_plain_observations() -> None:
    record = tictactoe_game(X_WINS, "g")
    model = ModelNumbers(value=np.full(5, 0.125), reward=np.full(5, -0.5))
    frame = render_step(record, 4, model=model, top=2, ascii_only=True)
    assert "value   search -0.500   return +1.000   model +0.125" in frame
    record.network_values = np.full(5, 0.75, np.float32)  # written by newer actors
    frame = render_step(record, 4, model=model, top=2, ascii_only=True)
    assert "value   search -0.500   network +0.750   return +1.000   model +0.125" in frame
    assert "reward  real   +1.000   model -0.500" in frame
    # 5 legal actions: the two likeliest (the chosen 2 first), then ties by action number.
    assert frame.splitlines()[-3:] == [
        "visits  over 5 legal actions (entropy 1.39 nats), top 2",
        "  2 ############             0.500 <",
        "  5 ###                      0.125",
    ]
    assert frame.splitlines()[1:5] == ["x o .", "x o .", ". . .", "x to play"]
    # Without a board kernel (an unknown game) the observation planes are drawn as stored
    # (tic-tac-toe's first axis is the display column): the mover's stones are x.
    record.game = "other"
    lines = render_step(record, 2).splitlines()
    assert lines[1:4] == ["x . .", "o . .", ". . ."]
    with pytest.raises(IndexError):
        render_step(record, 6)


def test_stepping_driven_by_keys() -> None:
    view = GameView.build(tictactoe_game(X_WINS, "g"))  # 6 frames: steps 0-4 and the end
    out = _Out()
    keys = ["n", "n", "p", "G", "right", "x", "g", "left", "end", "q", "n"]
    shown = step_through(view, keys, out)
    assert shown == [0, 1, 2, 1, 5, 0, 5]
    assert out.text.count("keys: n/space") == len(shown)
    assert out.text.startswith(view.frame(0))
    stepper = Stepper(3)
    assert [(stepper.press(k), stepper.index)[1] for k in ("b", " ", "enter", "down")] == [
        0,
        1,
        2,
        2,
    ]
    assert stepper.press("esc") is False


def test_decode_terminal_keys() -> None:
    assert decode_keys("\x1b[C\x1b[Dq\r \x1b[H\x1b[4~\x1b\x03") == [
        "right", "left", "q", "enter", " ", "home", "end", "esc", "ctrl-c",
    ]  # fmt: skip


def test_terminal_keys_from_a_pseudo_terminal() -> None:
    termios = pytest.importorskip("termios")
    import threading

    master, slave = os.openpty()
    with os.fdopen(slave, "r") as stream, os.fdopen(master, "wb", buffering=0) as keyboard:
        saved = termios.tcgetattr(slave)
        # Typed once cbreak mode is on: switching modes discards input typed before.
        threading.Timer(0.1, keyboard.write, [b"n\x1b[Cq"]).start()
        keys = terminal_keys(stream)
        got = [next(keys) for _ in range(3)]
        keys.close()
        assert got == ["n", "right", "q"]
        assert termios.tcgetattr(slave) == saved  # the terminal is restored


def test_play_at_a_speed() -> None:
    view = GameView.build(tictactoe_game(X_WINS, "g"))
    sleeps: list[float] = []
    out = _Out()
    assert play(view, out, fps=4, sleep=sleeps.append) == 6
    assert sleeps == [0.25] * 5
    assert out.text.count("game g (tictactoe)") == 6


def test_cli_game_prints_every_frame_when_not_a_terminal(
    run: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["replay", str(run), "--game", "a0-1"]) == 0
    out = capsys.readouterr().out
    assert out.count("game a0-1 (tictactoe)") == 7
    assert "result: o won" in out
    assert main(["replay", str(run), "--game", "latest", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["game_id"] == "a0-2" and len(doc["steps"]) == 9
    step = doc["steps"][0]
    assert step["action"] == 0 and step["return"] == 0.0 and step["root_value"] == -0.5
    assert step["legal_actions"] == list(range(9)) and step["observation"][0][0] == [0, 0, 0]
    assert doc["final_board"].splitlines()[-1] == "draw"


# --------------------------------------------------------------------------------------------
# Export


def test_export_gif(run: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "g.gif"
    assert main(["replay", str(run), "--game", "a0-0", "--export", str(path)]) == 0
    assert capsys.readouterr().err == f"wrote {path}\n"
    with Image.open(path) as gif:
        assert gif.format == "GIF" and gif.n_frames == 6
        sizes = set()
        colours = []
        for i in range(gif.n_frames):
            gif.seek(i)
            frame = gif.convert("L")
            sizes.add(frame.size)
            colours.append(np.asarray(frame).mean())
    assert len(sizes) == 1
    assert len(set(colours)) == 6  # every frame draws different text


def test_export_gif_of_an_image_game_draws_the_frame(tmp_path: Path) -> None:
    from muzero.replay.export import gif_frames

    record = _image_game(steps=3)
    frames = gif_frames(GameView.build(record))
    assert len(frames) == 4
    # The 10x10 frame is scaled x16, then the whole image x2; its pixel (0, 0) is plane 1's orange.
    pixel = frames[0].getpixel((2 * 8 + 5, 2 * 8 + 5))
    assert pixel == (255, 127, 14)


def test_export_mcap_for_foxglove_reads_back(run: Path, tmp_path: Path) -> None:
    path = tmp_path / "one.mcap"
    assert main(["replay", str(run), "--game", "a0-1", "--export", str(path)]) == 0
    result = read_games(path)
    assert result.problems == [] and result.finished
    (game,) = result.games
    original = open_logs(run).find("a0-1").record
    np.testing.assert_array_equal(game.actions, original.actions)
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        times = [m.log_time for _, c, m in make_reader(f).iter_messages(topics=["/step"])]
    assert np.all(np.diff(times) == 100_000_000)  # 10 steps a second on Foxglove's timeline


# --------------------------------------------------------------------------------------------
# Follow


def test_follow_prints_new_games_only(run: Path) -> None:
    out, err = _Out(), _Out()
    new = [tictactoe_game(X_WINS, f"b0-{i}", 1_700_000_100.0 + i) for i in range(3)]

    def sleep(_: float) -> None:
        # A second actor finishes one game between polls.
        with GameWriter(run / "replay", "b0", {}) as writer:
            writer.write(new.pop(0))

    printed = follow(run, out, err, poll_seconds=0.0, max_games=2, sleep=sleep, show_existing=1)
    assert printed == 2
    lines = out.text.splitlines()
    assert lines[0].startswith(_date(1_700_000_002.0) + "  a0-2  9 steps  draw")
    assert lines[1] == f"3 games in {run / 'replay'}; following new ones (Ctrl-C stops)"
    assert [line.split()[2] for line in lines[2:]] == ["b0-0", "b0-1"]
    assert lines[2].endswith("(b0-000000.mcap)")


def test_follow_stops_at_its_timeout(run: Path) -> None:
    now = [0.0]

    def sleep(seconds: float) -> None:
        now[0] += seconds

    out = _Out()
    printed = follow(run, out, _Out(), poll_seconds=1.0, timeout=3.0, sleep=sleep,
                     clock=lambda: now[0])  # fmt: skip
    assert printed == 0 and now[0] == 3.0
    with pytest.raises(StoreError, match="needs a run directory"):
        follow(next((run / "replay").glob("*.mcap")), out)


def test_cli_follow(run: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["replay", str(run), "--follow", "--timeout", "0", "--poll", "0"]) == 0
    assert "3 games in" in capsys.readouterr().out


# --------------------------------------------------------------------------------------------
# Bad input: one line naming the file and what is wrong


def _error(capsys: pytest.CaptureFixture[str], *argv: str) -> str:
    assert main(["replay", *argv]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("muzero: error: "), err
    return err.strip().removeprefix("muzero: error: ")


def test_not_an_mcap_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "notes.mcap"
    path.write_text("these are not the games you are looking for\n")
    assert _error(capsys, str(path)) == f"{path}: not an MCAP file (no MCAP magic)"
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    assert _error(capsys, str(empty)) == f"{empty}: empty file"
    assert (
        _error(capsys, str(tmp_path / "nope")) == f"{tmp_path / 'nope'}: no such file or directory"
    )
    (tmp_path / "bare").mkdir()
    assert "no replay segments" in _error(capsys, str(tmp_path / "bare"))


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
    summary = store._game_summary

    def newer(record, blocks):
        return {**summary(record, blocks), "format_version": 7}

    monkeypatch.setattr(store, "_game_summary", newer)
    run = write_run(tmp_path / "run", three_games()[:1])
    monkeypatch.undo()
    (path,) = (run / "replay").glob("*.mcap")
    assert _error(capsys, str(run)) == (
        f"{path}: game 'a0-0' skipped: record format version 7 is newer than this muzero "
        "reads (1); upgrade muzero"
    )
    monkeypatch.setattr(store, "FORMAT_VERSION", 3)
    run = write_run(tmp_path / "run3", three_games()[:1])
    monkeypatch.undo()
    (path,) = (run / "replay").glob("*.mcap")
    assert _error(capsys, str(path)) == (
        f"{path}: store format version 3 is newer than this muzero reads (1); upgrade muzero"
    )


def test_game_id_not_there(run: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert _error(capsys, str(run), "--game", "a0-9") == (
        f"{run}: no game 'a0-9' among 3 games; did you mean a0-2, a0-1, a0-0?"
    )
    assert (
        _error(capsys, str(run), "--game", "zzz")
        == f"{run}: no game 'zzz' among 3 games; e.g. a0-2"
    )


def test_bad_options(run: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert "use win, loss, draw" in _error(capsys, str(run), "--outcome", "great")
    assert "must end in .gif or .mcap" in _error(
        capsys, str(run), "--game", "a0-0", "--export", "x.txt"
    )
    assert "unroll at least 1 step" in _error(capsys, str(run), "--game", "a0-0", "--depth", "0",
                                              "--model", "x")  # fmt: skip


# --------------------------------------------------------------------------------------------


class _Out:
    """A text stream that keeps what is written (and is not a terminal)."""

    def __init__(self) -> None:
        self.parts: list[str] = []

    def write(self, text: str) -> int:
        self.parts.append(text)
        return len(text)

    def flush(self) -> None:
        pass

    def isatty(self) -> bool:
        return False

    @property
    def text(self) -> str:
        return "".join(self.parts)


def _image_game(steps: int):
    """A MinAtar-like game: [4, 10, 10] bool planes, plane 1 set at pixel (0, 0)."""
    record = tictactoe_game(X_WINS[:steps], "img")
    obs = np.zeros((steps, 4, 10, 10), np.bool_)
    obs[:, 1, 0, 0] = True
    obs[:, 3, 5, 5] = True
    record.observations = obs
    record.game = "minatar"
    record.to_play[:] = 0
    return record
