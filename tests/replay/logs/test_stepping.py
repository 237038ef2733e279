"""Stepping through frames by key names, terminal keys, playing at a speed, the command's frames."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from muzero.cli import main
from muzero.replay.logs.frames import GameView
from muzero.replay.logs.stepping import Stepper, decode_keys, play, step_through, terminal_keys
from tests.replay.fixtures import X_WINS, tictactoe_game
from tests.replay.logs.helpers import Out


def test_stepping_driven_by_keys() -> None:
    view = GameView.build(tictactoe_game(X_WINS, "g"))  # 6 frames: steps 0-4 and the end
    out = Out()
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
    out = Out()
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
