"""Stepping through a game's frames: by key names, at a fixed rate, and keys from a terminal.

Only `terminal_keys` needs a real terminal; tests drive `step_through` with a list of key names.
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable, Iterable, Iterator
from typing import TextIO

from muzero.replay.logs.frames import GameView

HELP = "keys: n/space/-> next   p/b/<- back   g first   G last   q quit"
_NEXT = {"n", " ", "l", "j", "right", "down", "enter"}
_BACK = {"p", "b", "h", "k", "left", "up", "backspace"}
_QUIT = {"q", "Q", "esc", "ctrl-c", "eof"}


class Stepper:
    """Position in a sequence of frames, moved by key names (see HELP)."""

    def __init__(self, num_frames: int, start: int = 0) -> None:
        """Start at frame ``start`` of ``num_frames``."""
        self.num_frames = num_frames
        self.index = min(max(start, 0), num_frames - 1)

    def press(self, key: str) -> bool:
        """Apply one key; False once the key asks to quit."""
        if key in _QUIT:
            return False
        if key in _NEXT:
            self.index = min(self.index + 1, self.num_frames - 1)
        elif key in _BACK:
            self.index = max(self.index - 1, 0)
        elif key in ("g", "home"):
            self.index = 0
        elif key in ("G", "end"):
            self.index = self.num_frames - 1
        return True


def step_through(
    view: GameView, keys: Iterable[str], out: TextIO, clear: bool = False, start: int = 0
) -> list[int]:
    """Show frame ``start``, then one frame per key until the keys end or one quits.

    Returns the frame indices shown, in order (tests drive this with a list of key names).
    """
    stepper = Stepper(view.num_frames, start)
    shown: list[int] = []

    def show() -> None:
        if clear:
            out.write("\x1b[2J\x1b[H")
        out.write(view.frame(stepper.index) + "\n" + HELP + "\n")
        out.flush()
        shown.append(stepper.index)

    show()
    for key in keys:
        before = stepper.index
        if not stepper.press(key):
            break
        if stepper.index != before:
            show()
    return shown


def play(
    view: GameView,
    out: TextIO,
    fps: float = 2.0,
    clear: bool = False,
    sleep: Callable[[float], None] = time.sleep,
) -> int:
    """Show every frame in turn, ``fps`` frames a second; returns the number shown."""
    for t in range(view.num_frames):
        if clear:
            out.write("\x1b[2J\x1b[H")
        out.write(view.frame(t) + "\n\n")
        out.flush()
        if t + 1 < view.num_frames and fps > 0:
            sleep(1.0 / fps)
    return view.num_frames


_ESCAPES = {
    "[A": "up",
    "[B": "down",
    "[C": "right",
    "[D": "left",
    "[H": "home",
    "[F": "end",
    "[1~": "home",
    "[4~": "end",
    "OH": "home",
    "OF": "end",
}


def decode_keys(data: str) -> list[str]:
    """Key names from raw terminal input (arrows and Home/End escapes, Enter, Ctrl-C, Esc)."""
    keys: list[str] = []
    i = 0
    while i < len(data):
        ch = data[i]
        if ch == "\x1b":
            for seq, name in _ESCAPES.items():
                if data.startswith(seq, i + 1):
                    keys.append(name)
                    i += 1 + len(seq)
                    break
            else:
                keys.append("esc")
                i += 1
            continue
        keys.append(
            {"\r": "enter", "\n": "enter", "\x03": "ctrl-c", "\x7f": "backspace"}.get(ch, ch)
        )
        i += 1
    return keys


def terminal_keys(stream: TextIO | None = None) -> Iterator[str]:
    """Key names read from a terminal in raw (cbreak) mode; restores the terminal at the end."""
    import termios
    import tty

    stream = stream or sys.stdin
    fd = stream.fileno()
    saved = termios.tcgetattr(fd)
    try:
        tty.setcbreak(fd)
        while True:
            data = os.read(fd, 32)
            if not data:
                yield "eof"
                return
            yield from decode_keys(data.decode(errors="replace"))
    finally:
        termios.tcsetattr(fd, termios.TCSADRAIN, saved)
