"""Following a running run: one summary line for each game its actors add."""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable
from typing import TextIO

from muzero.replay.logs.catalog import Entry, replay_directory
from muzero.replay.logs.listing import summary_line
from muzero.replay.store import DirectoryTailer, StoreError


def follow(
    path: str | os.PathLike[str],
    out: TextIO,
    err: TextIO = sys.stderr,
    *,
    poll_seconds: float = 1.0,
    max_games: int | None = None,
    timeout: float | None = None,
    show_existing: int = 0,
    on_game: Callable[[Entry], None] | None = None,
    sleep: Callable[[float], None] = time.sleep,
    clock: Callable[[], float] = time.monotonic,
) -> int:
    """Print a summary line for each game a running run adds; returns how many were printed.

    Games already there when it starts are counted, not printed (the last ``show_existing`` of
    them are). Stops after ``max_games`` new games or ``timeout`` seconds, else runs until
    interrupted. ``on_game`` also gets each new game (e.g. to play it).
    """
    path = os.fspath(path)
    if not os.path.isdir(path):
        raise StoreError(f"{path}: --follow needs a run directory or its replay/ folder")
    directory = replay_directory(path)
    tailer = DirectoryTailer(directory)
    existing = [Entry(g, p) for g, p in zip(tailer.poll(), tailer.last_paths, strict=True)]
    for entry in existing[len(existing) - show_existing :] if show_existing > 0 else []:
        out.write(summary_line(entry) + "\n")
    out.write(f"{len(existing)} games in {directory}; following new ones (Ctrl-C stops)\n")
    out.flush()
    printed = 0
    warned = len(tailer.warnings)
    for w in tailer.warnings:
        err.write(f"warning: {w}\n")
    start = clock()
    while max_games is None or printed < max_games:
        if timeout is not None and clock() - start >= timeout:
            break
        sleep(poll_seconds)
        new = [Entry(g, p) for g, p in zip(tailer.poll(), tailer.last_paths, strict=True)]
        for w in tailer.warnings[warned:]:
            err.write(f"warning: {w}\n")
        warned = len(tailer.warnings)
        for entry in new:
            if max_games is not None and printed >= max_games:
                break
            out.write(summary_line(entry) + "\n")
            out.flush()
            printed += 1
            if on_game is not None:
                on_game(entry)
    return printed
