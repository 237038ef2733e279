"""MCAP replay store: crash-safe segment files of whole games, and their recovery.

Layout
------
An actor writes ``<dir>/<actor>-<seq:06d>.mcap.tmp``. Every ``GameWriter.write`` (one game) or
``write_many`` (the games that finished at the same lockstep move) ends an MCAP chunk and flushes
it to the OS, so a finished game survives the writer being killed (``durable=True`` also fsyncs
each write, for power loss). After ``games_per_segment`` games, or on ``close()``, the
segment gets its summary and footer (``finish()``), is fsynced and renamed to ``.mcap``.

Channels (one segment)
----------------------
``/arrays``  message encoding ``muzero-arrays-v1``, no schema. All per-step arrays of a game, for
    steps ``[start, stop)``; a long game is split into several blocks of about ``block_bytes`` so no
    message (and chunk) grows without bound. Payload: ``u32`` little-endian header length, a UTF-8
    JSON header ``{"game_id", "start", "stop", "arrays": [[name, dtype.str, shape, nbytes], ...]}``,
    then each array's C-order bytes in header order. ``dtype.str`` (e.g. ``"|i1"``, ``"<f4"``,
    ``"|b1"``) carries byte order, so arrays round-trip bit for bit. Fields: observations (one frame
    per step, never stacked), actions, rewards, to_play, legal_masks, root_values, policy_targets,
    and network_values where the record has them (older files lack them).
``/step``    JSON with a JSON schema (Foxglove opens and plots it): game_id, index, action, reward,
    to_play, root_value, policy_entropy (``step_records="light"``, the default); ``"full"`` adds
    legal_actions and policy_target lists; ``"none"`` omits the channel. Written for viewing only:
    the reader takes every array from ``/arrays``. Non-finite floats are written as null.
``/image``   JSON with Foxglove's ``foxglove.RawImage`` schema: each step's observation as a
    picture, for image-like observations only (``foxglove.image_layout``; ``images=`` overrides),
    so Foxglove shows the game as video beside the ``/step`` plots. Older files lack it.
``/game``    JSON with a JSON schema: the game's summary. Written LAST for each game: a game is
    complete exactly when its ``/game`` message has been read after all its ``/arrays`` blocks.
Metadata record ``muzero``: the caller's strings (resolved config TOML, code version) plus
``format_version``, ``created``, ``actor`` and ``segment``.

Reading
-------
Files are read as a stream (never the seeking reader, which yields nothing on a file without a
summary), chunk by chunk with CRCs checked, so a truncated or ``.tmp`` file gives back every game
whose ``/game`` message lies in a complete chunk, and a damaged file every game before the damage.

Why a raw array channel
-----------------------
Measured on the 2-core dev machine (Python 3.11, mcap 1.6, zstd, one chunk and flush per game,
best of 3x5 runs while other jobs shared the CPUs, so +-30%): write = ``GameWriter.write``, read =
``read_games`` back to GameRecords, in µs per game (µs per step). "JSON" is the all-JSON layout:
one JSON ``/step`` message per step with every scalar plus legal-action and policy lists, one raw
``/observation`` message per step, a ``/game`` JSON summary.

    tic-tac-toe (T=9, A=9, obs (3,3,2) int8)     write          read         bytes/game
      JSON steps + raw observations              244 (27)       214 (24)     2062
      /arrays, no /step                          103 (11)        82 (9.1)    1007
      /arrays + light /step  (default)           163 (18)       107 (12)     1382
      /arrays + full /step                       253 (28)       108 (12)     2338
    MinAtar-like (T=200, A=6, obs (10,10,4) bool)
      JSON steps + raw observations             3921 (19.6)    3085 (15.4)  48737
      /arrays, no /step                          382 (1.9)      212 (1.1)   22470
      /arrays + light /step  (default)          1372 (6.9)      682 (3.4)   30889
      /arrays + full /step                      2922 (14.6)     741 (3.7)   45904
    ``durable=True`` (fsync per game) adds about 400 µs a game on this disk.
    ``/image`` (on by default for image-like observations) adds about 3-4 ms and 14 kB (+40%) to
    a MinAtar-like game of 200 steps, mostly mcap's cost per message: ``images=False`` where
    self-play throughput matters more than watching the games in Foxglove.

Sharing one chunk and flush among the games of a ``write_many`` halves both sides for
tic-tac-toe: 205 -> 118 µs written and 110 -> 58 µs tailed per game, batches of 32 against
one game per write (same machine, quiet, median of 3 runs over 4,096 random games).

The reader walks each chunk itself and skips ``/step`` and ``/image`` messages after unpacking
their record head: mcap's ``breakup_chunk`` built a message object for each. On 1,000 games
(119k steps) of a MinAtar Seaquest run, ``scripts/bench_store.py --source``, CPU time, median
of 3, 2-core AVX2 AMD EPYC, alone: read 22.4 -> 6.1 µs per step with the default views, and
writing cost 57 µs per step, of which ``/image`` 32 and light ``/step`` 19 (6 without either).

All-JSON costs 2.6x (tic-tac-toe) to 15x (MinAtar) the read time of ``/arrays``: 10k MinAtar games
take ~31 s to load instead of ~2 s, so the arrays travel raw and ``/step`` stays a light view
(``step_records="none"`` when self-play throughput matters: 600 tic-tac-toe games/s cost ~6% of a
core that way, ~10% with the light view, ~15% all-JSON).
"""

from __future__ import annotations

import io
import json
import math
import os
import re
import struct
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import IO, Any

import numpy as np
from mcap.data_stream import ReadDataStream
from mcap.exceptions import EndOfFile
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, Footer, Header, Message, Metadata
from mcap.stream_reader import StreamReader, get_chunk_data_stream
from mcap.writer import LIBRARY_IDENTIFIER, MCAP0_MAGIC, CompressionType, IndexType, Writer

from muzero.replay.foxglove import (
    RAW_IMAGE_SCHEMA,
    frame_pixels,
    image_layout,
    policy_entropy,
    raw_image_message,
)
from muzero.replay.records import ARRAY_FIELDS, OPTIONAL_STEP_DTYPES, GameRecord

FORMAT_VERSION = 1
ARRAYS_ENCODING = "muzero-arrays-v1"
METADATA_NAME = "muzero"
RESERVED_METADATA_KEYS = frozenset({"format_version", "created", "actor", "segment"})
SEGMENT_SUFFIX = ".mcap"
TMP_SUFFIX = ".mcap.tmp"

_COMPRESSION = {
    "zstd": CompressionType.ZSTD,
    "lz4": CompressionType.LZ4,
    "none": CompressionType.NONE,
    "": CompressionType.NONE,
}

_GAME_SCHEMA = {
    "title": "muzero.Game",
    "description": "Summary of one game; written after all of the game's steps.",
    "type": "object",
    "properties": {
        "format_version": {"type": "integer"},
        "game_id": {"type": "string"},
        "game": {"type": "string"},
        "seed": {"type": "integer"},
        "checkpoint_step": {"type": "integer"},
        "terminated": {"type": "boolean"},
        "length": {"type": "integer"},
        "num_actions": {"type": "integer"},
        "outcome": {"type": ["number", "null"], "description": "null: not finite"},
        "created": {"type": "number"},
        "blocks": {"type": "integer", "description": "number of /arrays messages"},
        "context": {"type": "integer", "description": "leading history-only steps"},
        "lookahead": {"type": "integer", "description": "trailing target-only steps"},
        "episode_start": {"type": "integer", "description": "episode step of step 0"},
        "episode_return": {"type": ["number", "null"], "description": "on an episode's end"},
    },
    "required": ["format_version", "game_id", "length", "blocks"],
}

_STEP_SCHEMA = {
    "title": "muzero.Step",
    "description": "One step of a game, for viewing; the arrays themselves are on /arrays.",
    "type": "object",
    "properties": {
        "game_id": {"type": "string"},
        "index": {"type": "integer"},
        "action": {"type": "integer"},
        # null stands for a non-finite float (JSON has none).
        "reward": {"type": ["number", "null"]},
        "to_play": {"type": "integer"},
        "root_value": {"type": ["number", "null"]},
        "policy_entropy": {
            "type": ["number", "null"],
            "description": "entropy of the search policy target, in nats",
        },
        "legal_actions": {"type": "array", "items": {"type": "integer"}},
        "policy_target": {"type": "array", "items": {"type": ["number", "null"]}},
    },
    "required": ["game_id", "index", "action", "reward", "to_play", "root_value"],
}

_STEP_RECORDS = ("full", "light", "none")


class StoreError(ValueError):
    """A replay-store failure; the message names the file."""


# --------------------------------------------------------------------------------------------
# Writing


def _segment_name(actor: str, seq: int) -> str:
    return f"{actor}-{seq:06d}"


def _stored_fields(record: GameRecord) -> tuple[str, ...]:
    """The array fields this record writes: all required ones and the optional ones it has."""
    extra = [name for name in OPTIONAL_STEP_DTYPES if getattr(record, name) is not None]
    return (*ARRAY_FIELDS, *extra)


def _encode_block(record: GameRecord, start: int, stop: int) -> bytes:
    names = _stored_fields(record)
    parts = [np.ascontiguousarray(getattr(record, name)[start:stop]) for name in names]
    header = {
        "game_id": record.game_id,
        "start": start,
        "stop": stop,
        "arrays": [
            [name, a.dtype.str, list(a.shape), a.nbytes]
            for name, a in zip(names, parts, strict=True)
        ],
    }
    head = json.dumps(header, separators=(",", ":")).encode()
    return b"".join([len(head).to_bytes(4, "little"), head, *(a.tobytes() for a in parts)])


def _json_number(x: float) -> str:
    # JSON has no NaN or infinity; null keeps the message parseable by Foxglove.
    return repr(x) if math.isfinite(x) else "null"


def _finite_or_none(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def _game_summary(record: GameRecord, blocks: int) -> dict[str, Any]:
    return {
        "format_version": FORMAT_VERSION,
        "game_id": record.game_id,
        "game": record.game,
        "seed": int(record.seed),
        "checkpoint_step": int(record.checkpoint_step),
        "terminated": bool(record.terminated),
        "length": record.length,
        "num_actions": record.num_actions,
        # JSON has no infinity or NaN (json.dumps would write the invalid token Infinity).
        "outcome": record.outcome if math.isfinite(record.outcome) else None,
        "created": float(record.created),
        "blocks": blocks,
        "context": int(record.context),
        "lookahead": int(record.lookahead),
        "episode_start": int(record.episode_start),
        "episode_return": _finite_or_none(record.episode_return),
        # Steps whose move was a random exploration move ([] for none; absent in older files).
        "explored": [] if record.explored is None else np.flatnonzero(record.explored).tolist(),
    }


class GameWriter:
    """Writes finished games into rotating, crash-safe MCAP segment files of one actor."""

    def __init__(
        self,
        directory: str | os.PathLike[str],
        actor: str,
        metadata: dict[str, str],
        games_per_segment: int = 2000,
        compression: str = "zstd",
        *,
        step_records: str = "light",
        durable: bool = False,
        block_bytes: int = 1 << 20,
        chunk_size: int = 1 << 20,
        images: bool | None = None,
        step_interval_ns: int = 1,
    ) -> None:
        """Prepare a writer; the first segment file is created by the first ``write``.

        ``images``: also write ``/image`` (foxglove.RawImage) per step; None means for image-like
        observations only (``foxglove.image_layout``). ``step_interval_ns``: log-time spacing of a
        game's steps (1 ns keeps games apart on the timeline; a viewing export uses ~0.1 s).
        """
        self.directory = os.fspath(directory)
        if not actor or "/" in actor or os.sep in actor or actor.startswith("."):
            raise StoreError(f"{self.directory}: actor name {actor!r} is not a plain file name")
        if games_per_segment < 1:
            raise StoreError(f"{self.directory}: games_per_segment must be >= 1")
        if compression not in _COMPRESSION:
            raise StoreError(
                f"{self.directory}: unknown compression {compression!r}; "
                f"choose one of {sorted(k for k in _COMPRESSION if k)}"
            )
        if step_records not in _STEP_RECORDS:
            raise StoreError(f"{self.directory}: step_records must be one of {_STEP_RECORDS}")
        for key, value in metadata.items():
            if not isinstance(key, str) or not isinstance(value, str):
                raise StoreError(
                    f"{self.directory}: metadata {key!r} must map str to str "
                    f"(MCAP metadata values are strings), got {type(value).__name__}"
                )
            if key in RESERVED_METADATA_KEYS:
                raise StoreError(f"{self.directory}: metadata key {key!r} is set by the store")
        if not os.path.isdir(self.directory):
            raise StoreError(f"{self.directory}: not a directory")
        self.actor = actor
        self.metadata = dict(metadata)
        self.games_per_segment = games_per_segment
        self.compression = compression
        self.step_records = step_records
        self.durable = durable
        self.block_bytes = max(1, int(block_bytes))
        self.chunk_size = chunk_size
        self.images = images
        self.step_interval_ns = max(1, int(step_interval_ns))
        self.finished_paths: list[str] = []
        self.games_written = 0
        self._seq = self._next_seq()
        self._file: IO[bytes] | None = None
        self._mcap: Writer | None = None
        self._tmp_path = ""
        self._segment_ids: set[str] = set()
        self._channels: dict[str, int] = {}
        self._closed = False

    def _next_seq(self) -> int:
        # Continue after any segment this actor left behind, so a restart never clobbers one.
        pattern = re.compile(re.escape(self.actor) + r"-(\d{6,})\.mcap(\.tmp)?$")
        seqs = [int(m.group(1)) for n in os.listdir(self.directory) if (m := pattern.match(n))]
        return max(seqs, default=-1) + 1

    @property
    def path(self) -> str:
        """Path of the segment being written ('' when none is open)."""
        return self._tmp_path

    def _open_segment(self) -> None:
        name = _segment_name(self.actor, self._seq)
        path = os.path.join(self.directory, name + TMP_SUFFIX)
        final = os.path.join(self.directory, name + SEGMENT_SUFFIX)
        if os.path.exists(final):
            raise StoreError(f"{final}: segment already exists")
        try:
            handle = open(path, "xb")  # closed in _finish_segment
        except OSError as e:
            raise StoreError(f"{path}: cannot create segment: {e}") from e
        writer = Writer(
            handle,
            chunk_size=self.chunk_size,
            compression=_COMPRESSION[self.compression],
            # Message indexes would add a record per channel to every one-game chunk; readers
            # here stream, and seeking readers (Foxglove) find chunks through the chunk index.
            index_types=IndexType.CHUNK | IndexType.METADATA | IndexType.ATTACHMENT,
        )
        writer.start(profile="", library=f"muzero-store/{FORMAT_VERSION} {LIBRARY_IDENTIFIER}")
        game_schema = writer.register_schema(
            "muzero.Game", "jsonschema", json.dumps(_GAME_SCHEMA).encode()
        )
        self._channels = {
            "/arrays": writer.register_channel(
                "/arrays",
                ARRAYS_ENCODING,
                0,
                {"format": "u32le header length, JSON header, raw C-order arrays"},
            ),
            "/game": writer.register_channel("/game", "json", game_schema),
        }
        if self.step_records != "none":
            step_schema = writer.register_schema(
                "muzero.Step", "jsonschema", json.dumps(_STEP_SCHEMA).encode()
            )
            self._channels["/step"] = writer.register_channel("/step", "json", step_schema)
        info = dict(self.metadata)
        info.update(
            format_version=str(FORMAT_VERSION),
            created=f"{time.time():.6f}",
            actor=self.actor,
            segment=name,
        )
        writer.add_metadata(METADATA_NAME, info)
        handle.flush()
        self._file, self._mcap, self._tmp_path = handle, writer, path
        self._segment_ids = set()

    def write(self, record: GameRecord) -> None:
        """Append one game as its own chunk, flushed to the OS; rotate when the segment is full."""
        self.write_many([record])

    def write_many(self, records: Sequence[GameRecord]) -> None:
        """Append games that finished together as one chunk, flushed to the OS once.

        Every game is on disk when this returns (SIGKILL-safe), as with ``write``; sharing a
        chunk and a flush costs writer and tailing reader far less than one chunk per game.
        Segments still rotate every ``games_per_segment`` games.
        """
        if self._closed:
            raise StoreError(f"{self.directory}: writer for actor {self.actor!r} is closed")
        pending = list(records)
        while pending:
            room = self.games_per_segment - len(self._segment_ids)
            batch, pending = pending[:room], pending[room:]
            self._write_batch(batch)
            if len(self._segment_ids) >= self.games_per_segment:
                self._finish_segment()

    def _write_batch(self, records: list[GameRecord]) -> None:
        where = self._tmp_path or self.directory
        ids: set[str] = set()
        for record in records:
            try:
                record.validate()
            except ValueError as e:
                raise StoreError(f"{where}: cannot write game: {e}") from e
            if not record.game_id:
                raise StoreError(f"{where}: cannot write a game without a game_id")
            if record.game_id in self._segment_ids or record.game_id in ids:
                raise StoreError(f"{where}: game_id {record.game_id!r} written twice")
            ids.add(record.game_id)
        if self._mcap is None:
            self._open_segment()
        assert self._mcap is not None and self._file is not None
        try:
            for record in records:
                self._write_messages(record)
            self._mcap.flush()  # ends the chunk and flushes Python's buffer: SIGKILL-safe now
            if self.durable:
                os.fsync(self._file.fileno())
        except Exception as e:
            path = self._tmp_path
            self._abandon_segment()
            names = ", ".join(repr(r.game_id) for r in records)
            raise StoreError(f"{path}: writing {names} failed: {e}") from e
        self._segment_ids |= ids
        self.games_written += len(records)

    def _write_messages(self, record: GameRecord) -> None:
        writer = self._mcap
        assert writer is not None
        base = int(record.created * 1e9) if record.created > 0 else time.time_ns()
        dt = self.step_interval_ns
        steps = record.length
        fields = _stored_fields(record)
        per_step = sum(getattr(record, n)[0:1].nbytes for n in fields) if steps else 1
        stride = max(1, self.block_bytes // max(1, per_step))
        # An empty game still gets one block so obs shape and action count survive.
        starts = list(range(0, steps, stride)) or [0]
        arrays_channel = self._channels["/arrays"]
        for seq, start in enumerate(starts):
            stop = min(steps, start + stride)
            writer.add_message(
                arrays_channel,
                log_time=base + start * dt,
                data=_encode_block(record, start, stop),
                publish_time=base + start * dt,
                sequence=seq,
            )
        if "/step" in self._channels:
            self._write_steps(record, base)
        layout = image_layout(record.observations.shape[1:])
        if self.images or (self.images is None and layout is not None):
            self._write_images(record, base, layout)
        writer.add_message(
            self._channels["/game"],
            log_time=base + steps * dt,
            data=json.dumps(
                _game_summary(record, len(starts)), separators=(",", ":"), allow_nan=False
            ).encode(),
            publish_time=base + steps * dt,
        )

    def _write_images(self, record: GameRecord, base: int, layout: str | None) -> None:
        if layout is None and record.observations.ndim == 4:
            layout = "chw"  # forced on for small planes (a board): draw them anyway
        if layout is None or record.length == 0:
            return
        writer = self._mcap
        assert writer is not None
        if "/image" not in self._channels:
            # Registered on first use: a segment of board games never gets the channel.
            schema = writer.register_schema(
                "foxglove.RawImage", "jsonschema", json.dumps(RAW_IMAGE_SCHEMA).encode()
            )
            self._channels["/image"] = writer.register_channel("/image", "json", schema)
        channel = self._channels["/image"]
        frames = frame_pixels(record.observations, layout)  # one numpy pass over all steps
        for i, pixels in enumerate(frames):
            t = base + i * self.step_interval_ns
            writer.add_message(
                channel,
                log_time=t,
                data=raw_image_message(pixels, t).encode(),
                publish_time=t,
            )

    def _write_steps(self, record: GameRecord, base: int) -> None:
        writer = self._mcap
        assert writer is not None
        channel = self._channels["/step"]
        gid = json.dumps(record.game_id)
        actions = record.actions.tolist()
        rewards = [_json_number(x) for x in record.rewards.tolist()]
        to_play = record.to_play.tolist()
        values = [_json_number(x) for x in record.root_values.tolist()]
        entropy = [_json_number(x) for x in policy_entropy(record.policy_targets).tolist()]
        dt = self.step_interval_ns
        if self.step_records == "full":
            legal = [json.dumps(np.flatnonzero(m).tolist()) for m in record.legal_masks]
            policy = [
                "[" + ",".join(map(_json_number, row)) + "]"
                for row in record.policy_targets.tolist()
            ]
        add = writer.add_message
        for i in range(record.length):
            # Formatted by hand: json.dumps of a dict costs more than the MCAP message itself.
            text = (
                f'{{"game_id":{gid},"index":{i},"action":{actions[i]},"reward":{rewards[i]},'
                f'"to_play":{to_play[i]},"root_value":{values[i]},'
                f'"policy_entropy":{entropy[i]}'
            )
            if self.step_records == "full":
                text += f',"legal_actions":{legal[i]},"policy_target":{policy[i]}'
            t = base + i * dt
            add(channel, log_time=t, data=(text + "}").encode(), publish_time=t)

    def _finish_segment(self) -> None:
        if self._mcap is None or self._file is None:
            return
        tmp = self._tmp_path
        final = tmp[: -len(TMP_SUFFIX)] + SEGMENT_SUFFIX
        try:
            self._mcap.finish()
            self._file.flush()
            os.fsync(self._file.fileno())
            self._file.close()
            os.rename(tmp, final)
            _fsync_directory(self.directory)
        except OSError as e:
            raise StoreError(f"{tmp}: cannot finish segment: {e}") from e
        finally:
            self._mcap, self._file, self._tmp_path = None, None, ""
            self._seq += 1
        self.finished_paths.append(final)

    def _abandon_segment(self) -> None:
        # Half a game may sit in the mcap writer's chunk buffer; it must never reach this file,
        # so the file is closed as it is (a .tmp that reads back every earlier game).
        try:
            if self._file is not None:
                self._file.close()
        except (OSError, ValueError):
            pass
        self._mcap, self._file, self._tmp_path = None, None, ""
        self._seq += 1

    def finish(self) -> None:
        """Finish the open segment now (footer, fsync, rename); the next write opens a new one."""
        self._finish_segment()

    def close(self) -> None:
        """Finish the open segment, if any; further writes raise StoreError."""
        if not self._closed:
            self._closed = True
            self._finish_segment()

    def __enter__(self) -> GameWriter:
        """Return self."""
        return self

    def __exit__(self, *exc: object) -> None:
        """Close, keeping every game written so far."""
        self.close()


def _fsync_directory(directory: str) -> None:
    # The rename is only durable once the directory entry is on disk.
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


# --------------------------------------------------------------------------------------------
# Reading


@dataclass
class ReadResult:
    """Every complete game of one file, plus what was wrong with the file."""

    path: str
    games: list[GameRecord] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)
    finished: bool = False  # the footer was read: the writer closed the file cleanly
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)


def _decode_block(data: bytes) -> tuple[str, int, int, dict[str, np.ndarray]]:
    head_len = int.from_bytes(data[:4], "little")
    header = json.loads(data[4 : 4 + head_len])
    offset = 4 + head_len
    arrays: dict[str, np.ndarray] = {}
    for name, dtype_str, shape, nbytes in header["arrays"]:
        dtype = np.dtype(dtype_str)
        count = math.prod(shape)
        if count * dtype.itemsize != nbytes or offset + nbytes > len(data):
            raise ValueError(f"array {name} header does not match the payload size")
        arrays[name] = np.frombuffer(data, dtype, count, offset).reshape(shape)
        offset += nbytes
    return str(header["game_id"]), int(header["start"]), int(header["stop"]), arrays


# A chunk's inner records: u8 opcode, u64 length, then the body. A message body starts with
# u16 channel id, u32 sequence, u64 log time and u64 publish time, then its data.
_RECORD_HEAD = struct.Struct("<BQ")
_CHANNEL_ID = struct.Struct("<H")
_MESSAGE_HEAD_BYTES = 22
_READ_TOPICS = frozenset({"/arrays", "/game"})


class _Scanner:
    """Streams MCAP records from one file, turning /arrays blocks and /game summaries into games.

    State (channel topics, the resume offset) survives between calls so a tailer can continue a
    growing file from the last point where no game was half read.
    """

    def __init__(self, path: str) -> None:
        self.path = path
        self.topics: dict[int, str] = {}
        self.pending: dict[str, list[tuple[int, int, dict[str, np.ndarray]]]] = {}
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
                if topic in _READ_TOPICS:
                    self._message(topic, data[body + _MESSAGE_HEAD_BYTES : end], games)
            elif opcode == Opcode.CHANNEL:
                channel = Channel.read(ReadDataStream(io.BytesIO(data[body:end])))
                self.topics[channel.id] = channel.topic
            offset = end

    def _message(self, topic: str | None, data: bytes, games: list[GameRecord]) -> None:
        if topic == "/arrays":
            try:
                gid, start, stop, arrays = _decode_block(data)
            except (ValueError, KeyError, TypeError) as e:
                self.problems.append(f"{self.path}: unreadable /arrays block skipped: {e}")
                return
            self.pending.setdefault(gid, []).append((start, stop, arrays))
        elif topic == "/game":
            self._complete(data, games)

    def _complete(self, data: bytes, games: list[GameRecord]) -> None:
        gid = "?"
        try:
            summary = json.loads(data)
            gid = str(summary["game_id"])
            blocks = sorted(self.pending.pop(gid, []), key=lambda b: b[0])
            if int(summary["format_version"]) > FORMAT_VERSION:
                raise ValueError(
                    f"record format version {summary['format_version']} is newer than this "
                    f"muzero reads ({FORMAT_VERSION}); upgrade muzero"
                )
            length = int(summary["length"])
            if len(blocks) != int(summary["blocks"]):
                raise ValueError(f"{len(blocks)} of {summary['blocks']} array blocks present")
            expect = 0
            for start, stop, _ in blocks:
                if start != expect:
                    raise ValueError(f"steps {expect}..{start} missing")
                expect = stop
            if expect != length:
                raise ValueError(f"{expect} of {length} steps present")
            arrays = {
                name: (
                    blocks[0][2][name].copy()
                    if len(blocks) == 1
                    else np.concatenate([b[2][name] for b in blocks])
                )
                for name in ARRAY_FIELDS
            }
            # Optional arrays (absent in older files) must be in every block or in none.
            for name in OPTIONAL_STEP_DTYPES:
                present = sum(name in b[2] for b in blocks)
                if present and present != len(blocks):
                    raise ValueError(f"{name} present in {present} of {len(blocks)} array blocks")
                if present:
                    arrays[name] = np.concatenate([b[2][name] for b in blocks])
            game = GameRecord(
                **arrays,
                game_id=gid,
                game=str(summary.get("game", "")),
                seed=int(summary.get("seed", 0)),
                checkpoint_step=int(summary.get("checkpoint_step", 0)),
                terminated=bool(summary.get("terminated", True)),
                created=float(summary.get("created", 0.0)),
                # Absent in files written before sequences existed: whole games.
                context=int(summary.get("context", 0)),
                lookahead=int(summary.get("lookahead", 0)),
                episode_start=int(summary.get("episode_start", 0)),
                episode_return=float(
                    summary["episode_return"]
                    if summary.get("episode_return") is not None
                    else "nan"
                ),
                explored=_explored_mask(summary.get("explored"), length),
            )
            game.validate()
        except (ValueError, KeyError, TypeError, IndexError) as e:
            self.problems.append(f"{self.path}: game {gid!r} skipped: {e}")
            return
        games.append(game)


def _explored_mask(steps: list[int] | None, length: int) -> np.ndarray | None:
    if not steps:
        return None
    mask = np.zeros(length, np.bool_)
    mask[np.asarray(steps, np.int64)] = True  # an index past the game raises IndexError
    return mask


def _runs_past_end(handle: IO[bytes], offset: int, size: int) -> bool:
    # A record's 9-byte opcode+length prefix says whether the file was cut inside it.
    try:
        handle.seek(offset)
        prefix = handle.read(9)
    except OSError:
        return False
    return len(prefix) < 9 or offset + 9 + int.from_bytes(prefix[1:], "little") > size


def _describe_stop(scanner: _Scanner, size: int) -> str:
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
            scanner = _Scanner(path)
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
        stop = _describe_stop(scanner, size)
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


@dataclass
class _Tailed:
    scanner: _Scanner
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
        stem = name[: -len(TMP_SUFFIX)] if name.endswith(TMP_SUFFIX) else name[: -len(".mcap")]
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
                tailed = self._files[key] = _Tailed(_Scanner(path))
            tailed.scanner.path = path
            games = tailed.scanner.scan(handle, info.st_size)
            tailed.size, tailed.mtime_ns = info.st_size, info.st_mtime_ns
        scanner = tailed.scanner
        self.warnings.extend(scanner.problems)
        scanner.problems = []
        # A .tmp file that stops mid-record is still being written; a finished one is damaged.
        if name.endswith(SEGMENT_SUFFIX) and scanner.error is not None and not tailed.warned:
            tailed.warned = True
            self.warnings.append(_describe_stop(scanner, info.st_size))
        fresh = [g for g in games if g.game_id not in self._seen]
        self._seen.update(g.game_id for g in fresh)
        return fresh
