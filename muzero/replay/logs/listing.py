"""Game-log viewer: list the games of a store, step through one, follow a running run.

Everything here is pure (records in, text out) except the thin terminal layer at the end
(`terminal_keys`), so tests drive the stepping view with a list of key names.

Perspective of the numbers in a frame (every one is from the side to move at step t):

- ``search``: the recorded root value nu_t of the search at step t;
- ``return``: the return that actually followed, z_t = sum_i d^i u_{t+1+i} with the per-ply
  discount d = gamma (one player) or -gamma (two players, whose rewards alternate sides), from
  `targets.n_step_values` with ``td_steps`` (0: Monte Carlo to the end; a cut game bootstraps
  from its last root value, as in training);
- ``reward``: u_{t+1} = rewards[t], what the mover got right after action a_t;
- with a model (``--model``): its value v^0 = f(h(o_t)) and its reward r^1 = g(h(o_t), a_t).
"""

from __future__ import annotations

import difflib
import fnmatch
import json
import math
import os
import re
import sys
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from datetime import datetime
from typing import Any, TextIO

import numpy as np

import games
from muzero.replay.foxglove import image_layout, observation_pixels, policy_entropy
from muzero.replay.records import GameRecord
from muzero.replay.store import (
    FORMAT_VERSION,
    METADATA_NAME,
    SEGMENT_SUFFIX,
    TMP_SUFFIX,
    DirectoryTailer,
    StoreError,
    read_games,
)
from muzero.replay.targets import n_step_values, ply_discount

# Games whose boards the viewer draws by replaying the recorded actions (all two-player).
_MARKS = "xo"


# --------------------------------------------------------------------------------------------
# Loading


@dataclass
class Entry:
    """One game and the segment file it came from."""

    record: GameRecord
    path: str


@dataclass
class Catalog:
    """Every readable game under a path, the warnings met while reading, and the log metadata."""

    source: str
    entries: list[Entry] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    metadata: dict[str, str] = field(default_factory=dict)  # the first segment's "muzero" record

    def find(self, game_id: str) -> Entry:
        """The game with this id (``latest``: the most recent); StoreError naming the source."""
        if not self.entries:
            raise StoreError(f"{self.source}: holds no complete game")
        if game_id == "latest":
            return max(self.entries, key=lambda e: e.record.created)
        for entry in self.entries:
            if entry.record.game_id == game_id:
                return entry
        ids = [e.record.game_id for e in self.entries]
        close = difflib.get_close_matches(game_id, ids, n=3)
        hint = f"; did you mean {', '.join(close)}?" if close else f"; e.g. {ids[-1]}"
        raise StoreError(f"{self.source}: no game {game_id!r} among {len(ids)} games{hint}")


def replay_directory(path: str | os.PathLike[str]) -> str:
    """The segment directory of a run directory (its ``replay/``) or of a replay folder."""
    path = os.fspath(path)
    inner = os.path.join(path, "replay")
    return inner if os.path.isdir(inner) else path


def _segment_paths(directory: str) -> list[str]:
    try:
        names = sorted(os.listdir(directory))
    except OSError as e:
        raise StoreError(f"{directory}: cannot list: {e.strerror or e}") from None
    return [
        os.path.join(directory, n)
        for n in names
        if n.endswith(SEGMENT_SUFFIX) or n.endswith(TMP_SUFFIX)
    ]


def open_logs(path: str | os.PathLike[str]) -> Catalog:
    """Read every game of an MCAP file, a run directory or its ``replay/`` folder.

    Raises StoreError (one line, naming the file) for a path that is missing or holds no
    segment, a single file that is not a readable MCAP store, and a record or store format newer
    than this code. A truncated or damaged file gives a warning saying how many games were
    recovered; other skipped games give a warning each.
    """
    path = os.fspath(path)
    if not os.path.exists(path):
        raise StoreError(f"{path}: no such file or directory")
    single = not os.path.isdir(path)
    if single:
        files = [path]
    else:
        directory = replay_directory(path)
        files = _segment_paths(directory)
        if not files:
            raise StoreError(f"{directory}: no replay segments (*.mcap) in this directory")
    catalog = Catalog(source=path)
    seen: set[str] = set()
    for file in files:
        if not os.path.exists(file) and file.endswith(TMP_SUFFIX):
            continue  # renamed to .mcap by its writer since the listing: read under that name
        result = read_games(file)
        info = result.metadata.get(METADATA_NAME, {})
        version = info.get("format_version", "")
        if version.isdigit() and int(version) > FORMAT_VERSION:
            raise StoreError(
                f"{file}: store format version {version} is newer than this muzero reads "
                f"({FORMAT_VERSION}); upgrade muzero"
            )
        for problem in result.problems:
            if "is newer than this muzero reads" in problem:
                raise StoreError(problem)
        unreadable = _unreadable(result.problems)
        if not result.games and unreadable:
            # Not a store at all: for one file this is the answer; in a folder, one bad file.
            if single:
                raise StoreError(unreadable)
            catalog.warnings.append(unreadable)
            continue
        if info and not catalog.metadata:
            catalog.metadata = dict(info)
        catalog.warnings.extend(_describe_problems(result.problems, result.games, file))
        for game in result.games:
            if game.game_id in seen:
                catalog.warnings.append(f"{file}: duplicate game {game.game_id!r} skipped")
                continue
            seen.add(game.game_id)
            catalog.entries.append(Entry(game, file))
    return catalog


_UNREADABLE = ("not an MCAP", "empty file", "cannot read", "inside the MCAP header")


def _unreadable(problems: list[str]) -> str:
    # The store's description of a file that is no store at all ('' when it is one).
    for problem in problems:
        if any(marker in problem for marker in _UNREADABLE):
            return problem.split("; recovered")[0]
    return ""


def _describe_problems(problems: list[str], games: list[GameRecord], path: str) -> list[str]:
    out = []
    for problem in problems:
        if "; recovered" in problem or "partial game(s) at the end dropped" in problem:
            continue  # folded into the one truncation line below
        out.append(problem)
    if any("; recovered" in p for p in problems):
        after = f"after game {games[-1].game_id!r}" if games else "before its first game"
        detail = next(p for p in problems if "; recovered" in p)
        detail = detail.split("; recovered")[0].removeprefix(f"{path}: ")
        out.append(f"{path}: truncated {after}; recovered {len(games)} complete games ({detail})")
    return out


def log_settings(metadata: dict[str, str]) -> tuple[float, int]:
    """(discount gamma, td_steps) from the resolved config stored with a log; (1.0, 0) if none."""
    text = metadata.get("config", "")
    if not text:
        return 1.0, 0
    try:
        from muzero.config import tomllib

        config = tomllib.loads(text)
    except Exception:  # a damaged config string must not stop the viewer
        return 1.0, 0
    discount = config.get("game", {}).get("discount", 1.0)
    td_steps = config.get("replay", {}).get("td_steps", 0)
    return float(discount), int(td_steps)


# --------------------------------------------------------------------------------------------
# Listing


def _marks(record: GameRecord) -> tuple[str, str] | None:
    """The marks of the two sides on the game's boards ('x', 'o'), where it has any."""
    spec = games.lookup(record.game)
    return None if spec is None else spec.player_marks


def is_two_player(record: GameRecord) -> bool:
    """True for zero-sum two-player games (rewards alternate sides every ply)."""
    spec = games.lookup(record.game)
    return record.num_players == 2 or (spec is not None and spec.num_players == 2)


def outcome_text(record: GameRecord) -> str:
    """'x won', 'o won', 'draw' (board games), 'p0 +1' (two players), or the return."""
    if record.length == 0:
        return "-"
    suffix = "" if record.terminated else " (cut)"
    if not is_two_player(record):
        return f"return {record.outcome:+.6g}{suffix}"
    outcome = record.outcome
    names = _marks(record) or ("p0", "p1")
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


# --------------------------------------------------------------------------------------------
# One frame


@dataclass
class ModelNumbers:
    """What a model predicts along a recorded game, for the stepping view."""

    value: np.ndarray  # [T] v^0 = f(h(o_t)), from the side to move at t
    reward: np.ndarray  # [T] r^1 = reward of g(h(o_t), a_t): predicts rewards[t]
    label: str = "model"


def realised_returns(record: GameRecord, discount: float = 1.0, td_steps: int = 0) -> np.ndarray:
    """z_t [T], the return that followed each step, from the side to move (see module doc)."""
    d = ply_discount(discount, is_two_player(record))
    return n_step_values(
        record.rewards, record.root_values, td_steps, d, terminated=bool(record.terminated)
    )


def board_texts(record: GameRecord) -> list[str] | None:
    """The board before each step and after the last, [T + 1] strings, for board games.

    The board is rebuilt by playing the recorded actions in the game's own kernel; None when
    the game has no kernel here or the actions are not a legal game from the start.
    """
    spec = games.lookup(record.game)
    if spec is None or not spec.replays_moves:
        return None
    game = games.make(record.game, num_envs=1)
    texts = [game.render(0)]
    try:
        for action in record.actions.tolist():
            game.step(np.array([action]))
            texts.append(game.render(0))
    except ValueError:
        return None
    return texts


_SHADES = " .:-=+*#%@"


def observation_text(observation: np.ndarray, to_play: int = 0, max_width: int = 48) -> str:
    """A text drawing of one observation: shaded pixels, a grid of planes, or the numbers."""
    pixels = observation_pixels(observation)
    if pixels is not None:
        grey = pixels if pixels.ndim == 2 else pixels.astype(np.float32).mean(-1)
        step = max(1, math.ceil(grey.shape[1] / max_width))
        # Terminal cells are about twice as tall as wide: take every other row of a column step.
        small = grey[:: 2 * step, ::step]
        index = (small.astype(np.float32) / 256 * len(_SHADES)).astype(int)
        return "\n".join("".join(_SHADES[i] for i in row) for row in index)
    if observation.ndim == 3 and observation.shape[0] <= 8:
        # Planes of a board: the mark of the first plane that is set; 2 planes are (mover, other).
        marks = (
            (_MARKS[to_play % 2], _MARKS[1 - to_play % 2])
            if observation.shape[0] == 2
            else "abcdefgh"
        )
        rows = []
        for i in range(observation.shape[1]):
            cells = []
            for j in range(observation.shape[2]):
                set_planes = np.flatnonzero(observation[:, i, j])
                cells.append(marks[set_planes[0]] if set_planes.size else ".")
            rows.append(" ".join(cells))
        return "\n".join(rows)
    flat = np.asarray(observation).ravel()
    shown = " ".join(f"{x:.3g}" for x in flat[:16].tolist())
    return f"observation [{' x '.join(map(str, observation.shape))}]: {shown}" + (
        " ..." if flat.size > 16 else ""
    )


def _player(record: GameRecord, t: int) -> str:
    if not is_two_player(record) or t >= record.length:
        return ""
    p = int(record.to_play[t])
    marks = _marks(record)
    return f"{marks[p]} to move" if marks else f"player {p} to move"


def _num(x: float) -> str:
    return f"{x:+.3f}" if math.isfinite(x) else "  n/a"


def render_step(
    record: GameRecord,
    t: int,
    *,
    returns: np.ndarray | None = None,
    board: Sequence[str] | None = None,
    model: ModelNumbers | None = None,
    show_board: bool = True,
    ascii_only: bool = False,
    top: int = 10,
    bar_width: int = 24,
) -> str:
    """The text frame of step t (0 <= t <= T; t = T is the final position).

    ``returns`` [T] from `realised_returns` (default: Monte Carlo, undiscounted); ``board``
    [T + 1] from `board_texts` (default: those, or else a drawing of the observation array, in
    the array's own layout); ``model`` adds the
    model's value and reward. The visit distribution is the search policy target over the legal
    actions, as bars; with more than ``top`` legal actions only the ``top`` likeliest (and the
    chosen one) are shown.
    """
    length = record.length
    if not 0 <= t <= length:
        raise IndexError(f"step {t} outside 0..{length} of game {record.game_id!r}")
    if returns is None:
        returns = realised_returns(record)
    if board is None and show_board:
        board = board_texts(record)
    lines = []
    who = _player(record, t)
    head = f"game {record.game_id}" + (f" ({record.game})" if record.game else "")
    where = f"step {t}/{length}" if t < length else f"end ({length} steps)"
    lines.append("   ".join(x for x in (head, where, who, f"ckpt {record.checkpoint_step}") if x))
    if show_board:
        if board is not None:
            lines.extend(board[t].splitlines())
        elif t < length:
            to_play = int(record.to_play[t])
            lines.extend(observation_text(record.observations[t], to_play).splitlines())
    if t == length:
        lines.append(f"result: {outcome_text(record)}")
        return "\n".join(lines)
    action = int(record.actions[t])
    value, ret, reward = float(record.root_values[t]), float(returns[t]), float(record.rewards[t])
    model_value = model_reward = ""
    if model is not None:
        model_value = f"   {model.label} {_num(float(model.value[t]))}"
        model_reward = f"   {model.label} {_num(float(model.reward[t]))}"
    lines.append(f"action {action}")
    # f's value when the actor played the move (newer records), beside the search's mean.
    played = record.network_values
    network = f"   network {_num(float(played[t]))}" if played is not None else ""
    lines.append(f"value   search {_num(value)}{network}   return {_num(ret)}{model_value}")
    lines.append(f"reward  real   {_num(reward)}{model_reward}")
    legal = np.flatnonzero(record.legal_masks[t])
    policy = record.policy_targets[t]
    entropy = float(policy_entropy(policy[None])[0])
    shown = legal
    if len(legal) > top:
        order = legal[np.argsort(-policy[legal], kind="stable")][:top]
        shown = np.sort(np.union1d(order, [action]))
    lines.append(
        f"visits  over {len(legal)} legal actions (entropy {entropy:.2f} nats)"
        + (f", top {top}" if len(legal) > top else "")
    )
    block = "#" if ascii_only else "\u2588"
    width = len(str(record.num_actions - 1))
    for a in shown.tolist():
        p = float(policy[a])
        bar = block * int(round(p * bar_width)) if math.isfinite(p) else "?"
        mark = " <" if a == action else ""
        lines.append(f"  {a:>{width}} {bar:<{bar_width}} {p:5.3f}{mark}")
    if action not in legal:
        lines.append(f"  (action {action} was not marked legal)")
    return "\n".join(lines)


@dataclass
class GameView:
    """Everything the frames of one game need, computed once."""

    record: GameRecord
    returns: np.ndarray  # [T]
    board: list[str] | None  # [T + 1]
    model: ModelNumbers | None = None

    @classmethod
    def build(
        cls,
        record: GameRecord,
        discount: float = 1.0,
        td_steps: int = 0,
        model: ModelNumbers | None = None,
    ) -> GameView:
        """Returns with the log's discount, the boards of a board game, the model's numbers."""
        return cls(record, realised_returns(record, discount, td_steps), board_texts(record), model)

    @property
    def num_frames(self) -> int:
        """T + 1: one frame per step and the final position."""
        return self.record.length + 1

    def frame(self, t: int, **kwargs: Any) -> str:
        """`render_step` of step t with this view's numbers."""
        return render_step(
            self.record, t, returns=self.returns, board=self.board, model=self.model, **kwargs
        )


# --------------------------------------------------------------------------------------------
# Stepping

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


# --------------------------------------------------------------------------------------------
# JSON


def _floats(a: np.ndarray) -> list[float | None]:
    return [float(x) if math.isfinite(x) else None for x in np.asarray(a, np.float64).tolist()]


def game_json(view: GameView, path: str) -> dict[str, Any]:
    """One game as plain JSON values: its summary, then every step with the viewer's numbers."""
    r = view.record
    entropy = policy_entropy(r.policy_targets)
    steps = []
    for t in range(r.length):
        legal = np.flatnonzero(r.legal_masks[t]).tolist()
        step = {
            "index": t,
            "to_play": int(r.to_play[t]),
            "action": int(r.actions[t]),
            "reward": _floats(r.rewards[t : t + 1])[0],
            "root_value": _floats(r.root_values[t : t + 1])[0],
            "return": _floats(view.returns[t : t + 1])[0],
            "legal_actions": legal,
            "policy_target": _floats(r.policy_targets[t]),
            "policy_entropy": float(entropy[t]),
            "observation": r.observations[t].tolist(),
        }
        if r.network_values is not None:
            step["network_value"] = _floats(r.network_values[t : t + 1])[0]
        if view.model is not None:
            step["model_value"] = _floats(view.model.value[t : t + 1])[0]
            step["model_reward"] = _floats(view.model.reward[t : t + 1])[0]
        if view.board is not None:
            step["board"] = view.board[t]
        steps.append(step)
    out = summary_row(Entry(r, path))
    out["steps"] = steps
    if view.board is not None:
        out["final_board"] = view.board[-1]
    return out


def dumps(value: Any) -> str:
    """JSON text with NaN and infinities as null (JSON has neither)."""
    return json.dumps(value, allow_nan=False, default=_default)


def _default(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


# --------------------------------------------------------------------------------------------
# Terminal keys (the only part that needs a real terminal)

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


def image_frames(record: GameRecord) -> list[np.ndarray] | None:
    """Pixels of each step's observation [T] for image-like games, else None."""
    if image_layout(record.observations.shape[1:]) is None:
        return None
    return [observation_pixels(o) for o in record.observations]  # type: ignore[misc]
