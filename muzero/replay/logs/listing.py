"""The table of a log's games: outcome text, filters, one row or line per game, JSON text."""

from __future__ import annotations

import fnmatch
import json
import os
import re
from collections.abc import Callable, Sequence
from datetime import datetime
from typing import Any

import numpy as np

import games
from muzero.replay.logs.catalog import Entry
from muzero.replay.records import GameRecord


def player_marks(record: GameRecord) -> tuple[str, str] | None:
    """The marks of the two sides on the game's boards ('x', 'o'), where it has any."""
    spec = games.lookup(record.game)
    return None if spec is None else spec.player_marks


def is_two_player(record: GameRecord) -> bool:
    """True for zero-sum two-player games (rewards alternate sides every ply)."""
    spec = games.lookup(record.game)
    return record.num_players == 2 or (spec is not None and spec.num_players == 2)


def outcome_text(record: GameRecord) -> str:
    """'x won', 'o won', 'draw' (board games), 'p0 won' (two players), or the return."""
    if record.length == 0:
        return "-"
    suffix = "" if record.terminated else " (cut)"
    if not is_two_player(record):
        return f"return {record.outcome:+.6g}{suffix}"
    outcome = record.outcome
    names = player_marks(record) or ("p0", "p1")
    if outcome > 0:
        text = f"{names[0]} won"
    elif outcome < 0:
        text = f"{names[1]} won"
    else:
        text = "draw"
    return text + suffix


def parse_outcome(text: str) -> Callable[[float], bool]:
    """A predicate over ``GameRecord.outcome``: win, loss, draw (player 0's view) or OP NUMBER.

    OP is one of > >= < <= = (e.g. ``">=10"`` for returns of at least 10).
    """
    named = {"win": lambda x: x > 0, "loss": lambda x: x < 0, "draw": lambda x: x == 0}
    key = text.strip().lower()
    if key in named:
        return named[key]
    match = re.fullmatch(r"\s*(>=|<=|==|=|>|<)\s*([-+]?[0-9.]+(?:e[-+]?\d+)?)\s*", text)
    if not match:
        raise ValueError(
            f"--outcome {text!r}: use win, loss, draw (player 0's view) or e.g. '>=10', '<0'"
        )
    op, value = match.group(1), float(match.group(2))
    ops = {
        ">": lambda x: x > value,
        ">=": lambda x: x >= value,
        "<": lambda x: x < value,
        "<=": lambda x: x <= value,
        "=": lambda x: x == value,
        "==": lambda x: x == value,
    }
    return ops[op]


def filter_entries(
    entries: Sequence[Entry],
    pattern: str | None = None,
    min_length: int = 0,
    outcome: str | None = None,
    last: int | None = None,
) -> list[Entry]:
    """Games whose id matches the glob ``pattern``, of at least ``min_length`` steps, whose
    outcome passes ``parse_outcome(outcome)``; then the ``last`` N most recently finished."""
    keep = list(entries)
    if pattern:
        keep = [e for e in keep if fnmatch.fnmatchcase(e.record.game_id, pattern)]
    if min_length:
        keep = [e for e in keep if e.record.length >= min_length]
    if outcome:
        test = parse_outcome(outcome)
        keep = [e for e in keep if test(e.record.outcome)]
    if last is not None:
        # Stable sort: games finished at the same time stay in file order.
        keep = sorted(keep, key=lambda e: e.record.created)[-last:] if last > 0 else []
    return keep


def _date(created: float) -> str:
    return datetime.fromtimestamp(created).strftime("%Y-%m-%d %H:%M:%S") if created > 0 else "-"


def summary_row(entry: Entry) -> dict[str, Any]:
    """The listing columns of one game as plain values (for the table and ``--json``)."""
    r = entry.record
    return {
        "game_id": r.game_id,
        "file": os.path.basename(entry.path),
        "game": r.game,
        "length": r.length,
        "outcome": r.outcome,
        "result": outcome_text(r),
        "checkpoint_step": r.checkpoint_step,
        "terminated": r.terminated,
        "created": r.created,
        "date": _date(r.created),
    }


_COLUMNS = (
    ("id", "game_id"),
    ("file", "file"),
    ("length", "length"),
    ("result", "result"),
    ("checkpoint", "checkpoint_step"),
    ("date", "date"),
)


def format_table(entries: Sequence[Entry]) -> str:
    """A fixed-width table of games: id, file, length, outcome or return, checkpoint, date."""
    rows = [[str(summary_row(e)[key]) for _, key in _COLUMNS] for e in entries]
    heads = [name for name, _ in _COLUMNS]
    widths = [max(len(h), *(len(r[i]) for r in rows)) if rows else len(h) for i, h in
              enumerate(heads)]  # fmt: skip
    numeric = {2, 4}

    def line(cells: list[str]) -> str:
        return "  ".join(
            c.rjust(w) if i in numeric else c.ljust(w)
            for i, (c, w) in enumerate(zip(cells, widths, strict=True))
        ).rstrip()

    return "\n".join([line(heads), *(line(r) for r in rows)])


def summary_line(entry: Entry) -> str:
    """One line per game, for ``--follow``."""
    row = summary_row(entry)
    return (
        f"{row['date']}  {row['game_id']}  {row['length']} steps  {row['result']}  "
        f"checkpoint {row['checkpoint_step']}  ({row['file']})"
    )


def dumps(value: Any) -> str:
    """JSON text with NaN and infinities as null (JSON has neither)."""
    return json.dumps(value, allow_nan=False, default=_default)


def _default(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")
