"""Exporting one game: an animated GIF, and an MCAP file for Foxglove that reads back."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from PIL import Image

from muzero.cli import main
from muzero.replay.logs.catalog import open_logs
from muzero.replay.logs.export import gif_frames
from muzero.replay.logs.frames import GameView
from muzero.replay.store import read_games
from tests.replay.fixtures import image_game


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
    record = image_game(steps=3)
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
    with open(path, "rb") as f:
        times = [m.log_time for _, c, m in make_reader(f).iter_messages(topics=["/step"])]
    assert np.all(np.diff(times) == 100_000_000)  # 10 steps a second on Foxglove's timeline
