"""Tailing a replay store: the games appended to a directory since the last poll."""

from __future__ import annotations

import os
from dataclasses import dataclass

from muzero.replay.records import GameRecord
from muzero.replay.store.format import SEGMENT_SUFFIX, TMP_SUFFIX
from muzero.replay.store.reader import SegmentScanner, describe_stop


@dataclass
class _Tailed:
    scanner: SegmentScanner
    size: int = -1
    mtime_ns: int = -1
    warned: bool = False


class DirectoryTailer:
    """Incrementally returns games appended to a replay directory since the previous poll.

    Files are tracked by (segment name without ``.tmp``, device, inode), so a ``.tmp`` file keeps
    its read position across its rename to ``.mcap`` and only new bytes are read; games are also
    keyed by game_id so none is returned twice. Unchanged and finished files cost one ``stat``.
    """

    def __init__(self, directory: str | os.PathLike[str]) -> None:
        """Watch ``directory``; nothing is read until the first ``poll``."""
        self.directory = os.fspath(directory)
        self.warnings: list[str] = []
        self._files: dict[tuple[str, int, int], _Tailed] = {}
        self._seen: set[str] = set()
        self.last_paths: list[str] = []  # the file of each game the last poll returned

    def poll(self) -> list[GameRecord]:
        """Return the complete games not returned before; problems go to ``self.warnings``."""
        self.last_paths = []
        try:
            entries = sorted(os.scandir(self.directory), key=lambda e: e.name)
        except OSError:
            return []  # not created yet, or gone: nothing to tail
        new: list[GameRecord] = []
        for entry in entries:
            if entry.name.endswith(SEGMENT_SUFFIX) or entry.name.endswith(TMP_SUFFIX):
                games = self._poll_file(entry)
                new.extend(games)
                self.last_paths.extend([entry.path] * len(games))
        return new

    def _poll_file(self, entry: os.DirEntry[str]) -> list[GameRecord]:
        name, path = entry.name, entry.path
        stem = (
            name[: -len(TMP_SUFFIX)] if name.endswith(TMP_SUFFIX) else name[: -len(SEGMENT_SUFFIX)]
        )
        try:
            info = entry.stat()
        except OSError:
            return []  # renamed or removed since the listing: the next poll finds it
        key = (stem, info.st_dev, info.st_ino)
        tailed = self._files.get(key)
        if tailed is not None and (
            tailed.scanner.finished
            or (info.st_size, info.st_mtime_ns) == (tailed.size, tailed.mtime_ns)
        ):
            return []
        try:
            handle = open(path, "rb")
        except OSError:
            return []
        with handle:
            info = os.fstat(handle.fileno())
            if (info.st_dev, info.st_ino) != key[1:]:
                return []  # replaced since the listing: the next poll sees the new file
            if tailed is None or info.st_size < tailed.size:
                tailed = self._files[key] = _Tailed(SegmentScanner(path))
            tailed.scanner.path = path
            games = tailed.scanner.scan(handle, info.st_size)
            tailed.size, tailed.mtime_ns = info.st_size, info.st_mtime_ns
        scanner = tailed.scanner
        self.warnings.extend(scanner.problems)
        scanner.problems = []
        # A .tmp file that stops mid-record is still being written; a finished one is damaged.
        if name.endswith(SEGMENT_SUFFIX) and scanner.error is not None and not tailed.warned:
            tailed.warned = True
            self.warnings.append(describe_stop(scanner, info.st_size))
        fresh = [g for g in games if g.game_id not in self._seen]
        self._seen.update(g.game_id for g in fresh)
        return fresh
