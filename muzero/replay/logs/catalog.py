"""The games of a replay log: every readable game under a file, a run directory or its replay/
folder, with one warning per problem and the log's stored settings."""

from __future__ import annotations

import difflib
import os
from dataclasses import dataclass, field

from muzero.replay.records import GameRecord
from muzero.replay.store import (
    FORMAT_VERSION,
    METADATA_NAME,
    SEGMENT_SUFFIX,
    TMP_SUFFIX,
    StoreError,
    read_games,
)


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
