"""The MCAP replay store: crash-safe segment files of whole games (docs/replay-format.md)."""

from muzero.replay.store.format import (
    ARRAYS_ENCODING,
    FORMAT_VERSION,
    METADATA_NAME,
    RESERVED_METADATA_KEYS,
    SEGMENT_SUFFIX,
    TMP_SUFFIX,
    StoreError,
)
from muzero.replay.store.reader import ReadResult, load_directory, read_games, read_metadata
from muzero.replay.store.tailer import DirectoryTailer
from muzero.replay.store.writer import GameWriter

__all__ = [
    "ARRAYS_ENCODING",
    "FORMAT_VERSION",
    "METADATA_NAME",
    "RESERVED_METADATA_KEYS",
    "SEGMENT_SUFFIX",
    "TMP_SUFFIX",
    "DirectoryTailer",
    "GameWriter",
    "ReadResult",
    "StoreError",
    "load_directory",
    "read_games",
    "read_metadata",
]
