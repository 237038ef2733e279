"""Reading a replay store: every complete game of a segment, whole or cut off, and of a folder.

Files are read as a stream, chunk by chunk with CRCs checked, never through the seeking reader
(which yields nothing on a file without a summary), so a truncated or ``.tmp`` file gives back
every game whose ``/game`` message lies in a complete chunk, and a damaged file every game
before the damage. The recovery rules are in docs/replay-format.md.
"""

from __future__ import annotations

import io
import json
import os
import struct
from dataclasses import dataclass, field
from typing import IO

from mcap.data_stream import ReadDataStream
from mcap.exceptions import EndOfFile
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, Footer, Header, Message, Metadata
from mcap.stream_reader import StreamReader, get_chunk_data_stream
from mcap.writer import MCAP0_MAGIC

from muzero.replay.records import GameRecord
from muzero.replay.store.format import (
    READ_TOPICS,
    SEGMENT_SUFFIX,
    TMP_SUFFIX,
    Block,
    StoreError,
    decode_block,
    decode_game,
)


@dataclass
class ReadResult:
    """Every complete game of one file, plus what was wrong with the file."""

    path: str
    games: list[GameRecord] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)
    finished: bool = False  # the footer was read: the writer closed the file cleanly
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)


# A chunk's inner records: u8 opcode, u64 length, then the body. A message body starts with
# u16 channel id, u32 sequence, u64 log time and u64 publish time, then its data.
_RECORD_HEAD = struct.Struct("<BQ")
_CHANNEL_ID = struct.Struct("<H")
_MESSAGE_HEAD_BYTES = 22


class SegmentScanner:
    """Streams MCAP records from one file, turning /arrays blocks and /game summaries into games.

    State (channel topics, the resume offset) survives between calls so a tailer can continue a
    growing file from the last point where no game was half read.
    """

    def __init__(self, path: str) -> None:
        """Nothing is read until ``scan``."""
        self.path = path
        self.topics: dict[int, str] = {}
        self.pending: dict[str, list[Block]] = {}  # game_id -> its blocks so far
        self.metadata: dict[str, dict[str, str]] = {}
        self.problems: list[str] = []
        self.resume = 0  # byte offset after the last record that left no game half read
        self.finished = False
        self.header_seen = False
        self.magic_ok = False
        self.read_to = 0  # byte offset after the last record read and decoded
        self.truncated = False  # the unreadable record runs past the end of the file
        self.error: BaseException | None = None

    def scan(self, handle: IO[bytes], size: int) -> list[GameRecord]:
        """Read from ``self.resume`` to the end or the first unreadable record."""
        games: list[GameRecord] = []
        self.error = None
        self.pending = {}
        if self.resume == 0:
            self.magic_ok = handle.read(len(MCAP0_MAGIC)) == MCAP0_MAGIC
        handle.seek(self.resume)
        reader = StreamReader(
            handle,
            skip_magic=self.resume > 0,
            emit_chunks=True,
            # No record can be longer than the file; this keeps a damaged length field from
            # asking for gigabytes.
            record_size_limit=max(size, 64),
        )
        self.read_to = self.resume
        try:
            for record in reader.records:
                if isinstance(record, Chunk):
                    self._handle_chunk(record, games)
                elif isinstance(record, Footer):
                    self.finished = True
                else:
                    self._handle(record, games)
                # Only now is the record fully used: a chunk that fails to decode is the damage.
                self.read_to = handle.tell()
                if not self.pending:
                    self.resume = self.read_to
        except Exception as e:  # any parse failure means: stop here, keep the rest
            self.error = e
            self.finished = False
            self.truncated = _runs_past_end(handle, self.read_to, size)
        else:
            if not self.pending:
                self.resume = handle.tell()
        return games

    def _handle(self, record: object, games: list[GameRecord]) -> None:
        if isinstance(record, Message):
            self._message(self.topics.get(record.channel_id), record.data, games)
        elif isinstance(record, Channel):
            self.topics[record.id] = record.topic
        elif isinstance(record, Header):
            self.header_seen = True
        elif isinstance(record, Metadata):
            self.metadata[record.name] = dict(record.metadata)

    def _handle_chunk(self, chunk: Chunk, games: list[GameRecord]) -> None:
        """Walk one chunk's records, decoding only channels and the messages read needs.

        mcap's `breakup_chunk` builds a Message through five stream reads for every record;
        the light /step view is one record per step that the reader never uses, and was 80%
        of `read_games`' time on a MinAtar segment (cProfile). Here a skipped message costs
        one unpack of its record head.
        """
        stream, size = get_chunk_data_stream(chunk, validate_crc=True)
        data = stream.read(size)
        offset = 0
        while offset < size:
            opcode, length = _RECORD_HEAD.unpack_from(data, offset)
            body = offset + _RECORD_HEAD.size
            end = body + length
            if end > size:
                raise ValueError(f"a record in the chunk runs {end - size} bytes past its end")
            if opcode == Opcode.MESSAGE:
                if length < _MESSAGE_HEAD_BYTES:
                    raise ValueError(f"a message record of {length} bytes has no room for its head")
                (channel_id,) = _CHANNEL_ID.unpack_from(data, body)
                topic = self.topics.get(channel_id)
                if topic in READ_TOPICS:
                    self._message(topic, data[body + _MESSAGE_HEAD_BYTES : end], games)
            elif opcode == Opcode.CHANNEL:
                channel = Channel.read(ReadDataStream(io.BytesIO(data[body:end])))
                self.topics[channel.id] = channel.topic
            offset = end

    def _message(self, topic: str | None, data: bytes, games: list[GameRecord]) -> None:
        if topic == "/arrays":
            try:
                gid, block = decode_block(data)
            except (ValueError, KeyError, TypeError) as e:
                self.problems.append(f"{self.path}: unreadable /arrays block skipped: {e}")
                return
            self.pending.setdefault(gid, []).append(block)
        elif topic == "/game":
            self._complete(data, games)

    def _complete(self, data: bytes, games: list[GameRecord]) -> None:
        gid = "?"
        try:
            summary = json.loads(data)
            gid = str(summary["game_id"])
            game = decode_game(summary, self.pending.pop(gid, []))
        except (ValueError, KeyError, TypeError, IndexError) as e:
            self.problems.append(f"{self.path}: game {gid!r} skipped: {e}")
            return
        games.append(game)


def _runs_past_end(handle: IO[bytes], offset: int, size: int) -> bool:
    # A record's 9-byte opcode+length prefix says whether the file was cut inside it.
    try:
        handle.seek(offset)
        prefix = handle.read(9)
    except OSError:
        return False
    return len(prefix) < 9 or offset + 9 + int.from_bytes(prefix[1:], "little") > size


def describe_stop(scanner: SegmentScanner, size: int) -> str:
    """One line naming the file and why the scan of its ``size`` bytes stopped early."""
    path, error, offset = scanner.path, scanner.error, scanner.read_to
    if not scanner.magic_ok:
        return f"{path}: not an MCAP file (no MCAP magic)"
    if not scanner.header_seen:
        return f"{path}: truncated or damaged inside the MCAP header"
    if isinstance(error, EndOfFile) and offset >= size:
        return f"{path}: ends without a footer (writer did not close it)"
    if scanner.truncated:
        return f"{path}: truncated inside the record at byte {offset} of {size}"
    what = f"{type(error).__name__}: {error}" if str(error) else type(error).__name__
    return f"{path}: damaged at byte {offset} of {size} ({what})"


def read_games(path: str | os.PathLike[str]) -> ReadResult:
    """Read every complete game of one segment; damage is reported in ``problems``, never raised."""
    path = os.fspath(path)
    result = ReadResult(path=path)
    try:
        with open(path, "rb") as handle:
            size = os.fstat(handle.fileno()).st_size
            if size == 0:
                result.problems.append(f"{path}: empty file")
                return result
            scanner = SegmentScanner(path)
            result.games = scanner.scan(handle, size)
    except OSError as e:
        result.problems.append(f"{path}: cannot read: {e}")
        return result
    result.finished = scanner.finished
    result.metadata = scanner.metadata
    result.problems.extend(scanner.problems)
    if scanner.pending:
        result.problems.append(f"{path}: {len(scanner.pending)} partial game(s) at the end dropped")
    if scanner.error is not None:
        stop = describe_stop(scanner, size)
        if scanner.magic_ok:
            stop += f"; recovered {len(result.games)} complete game(s)"
        result.problems.append(stop)
    return result


def read_metadata(path: str | os.PathLike[str]) -> dict[str, dict[str, str]]:
    """Return the MCAP metadata records of a segment as ``{name: {key: value}}``."""
    path = os.fspath(path)
    metadata: dict[str, dict[str, str]] = {}
    header_seen = False
    try:
        with open(path, "rb") as handle:
            size = os.fstat(handle.fileno()).st_size
            reader = StreamReader(handle, emit_chunks=True, record_size_limit=max(size, 64))
            try:
                for record in reader.records:
                    if isinstance(record, Header):
                        header_seen = True
                    elif isinstance(record, Metadata):
                        metadata[record.name] = dict(record.metadata)
            except Exception as e:  # a cut file keeps the metadata before the cut
                if not header_seen:
                    raise StoreError(f"{path}: not an MCAP file") from e
    except OSError as e:
        raise StoreError(f"{path}: cannot read: {e}") from e
    return metadata


def _segment_files(directory: str) -> list[str]:
    try:
        names = os.listdir(directory)
    except OSError as e:
        raise StoreError(f"{directory}: cannot list replay directory: {e}") from e
    return sorted(n for n in names if n.endswith(SEGMENT_SUFFIX) or n.endswith(TMP_SUFFIX))


def load_directory(directory: str | os.PathLike[str]) -> tuple[list[GameRecord], list[str]]:
    """Load the games of every ``.mcap`` and ``.mcap.tmp`` segment, in name order, with warnings."""
    directory = os.fspath(directory)
    games: list[GameRecord] = []
    warnings: list[str] = []
    seen: set[str] = set()
    names = _segment_files(directory)
    listed = set(names)
    for name in names:
        path = os.path.join(directory, name)
        if name.endswith(TMP_SUFFIX) and not os.path.exists(path):
            # Renamed by its writer since the listing: read it under its final name, once.
            final = name[: -len(TMP_SUFFIX)] + SEGMENT_SUFFIX
            if final in listed:
                continue
            path = os.path.join(directory, final)
        result = read_games(path)
        warnings.extend(result.problems)
        for game in result.games:
            if game.game_id in seen:
                warnings.append(f"{path}: duplicate game {game.game_id!r} skipped")
                continue
            seen.add(game.game_id)
            games.append(game)
    return games, warnings
