"""Writing a replay store: one actor's games into rotating, crash-safe MCAP segment files.

Every ``write`` or ``write_many`` ends an MCAP chunk and flushes it to the OS, so a written game
survives the writer being killed; a full segment gets its summary and footer, is fsynced and
renamed from ``.mcap.tmp`` to ``.mcap``. The layout is in docs/replay-format.md.
"""

from __future__ import annotations

import json
import os
import re
import time
from collections.abc import Sequence
from typing import IO

import numpy as np
from mcap.writer import LIBRARY_IDENTIFIER, IndexType, Writer

from muzero.replay.records import GameRecord
from muzero.replay.store.format import (
    ARRAYS_ENCODING,
    COMPRESSION,
    FORMAT_VERSION,
    GAME_SCHEMA,
    METADATA_NAME,
    RESERVED_METADATA_KEYS,
    SEGMENT_SUFFIX,
    STEP_RECORDS,
    STEP_SCHEMA,
    TMP_SUFFIX,
    StoreError,
    encode_block,
    game_summary,
    json_number,
    segment_name,
    stored_fields,
)
from muzero.replay.store.foxglove import (
    RAW_IMAGE_SCHEMA,
    frame_pixels,
    image_layout,
    policy_entropy,
    raw_image_message,
)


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
        if compression not in COMPRESSION:
            raise StoreError(
                f"{self.directory}: unknown compression {compression!r}; "
                f"choose one of {sorted(k for k in COMPRESSION if k)}"
            )
        if step_records not in STEP_RECORDS:
            raise StoreError(f"{self.directory}: step_records must be one of {STEP_RECORDS}")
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
        name = segment_name(self.actor, self._seq)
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
            compression=COMPRESSION[self.compression],
            # Message indexes would add a record per channel to every one-game chunk; readers
            # here stream, and seeking readers (Foxglove) find chunks through the chunk index.
            index_types=IndexType.CHUNK | IndexType.METADATA | IndexType.ATTACHMENT,
        )
        writer.start(profile="", library=f"muzero-store/{FORMAT_VERSION} {LIBRARY_IDENTIFIER}")
        game_schema = writer.register_schema(
            "muzero.Game", "jsonschema", json.dumps(GAME_SCHEMA).encode()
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
                "muzero.Step", "jsonschema", json.dumps(STEP_SCHEMA).encode()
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
        fields = stored_fields(record)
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
                data=encode_block(record, start, stop),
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
                game_summary(record, len(starts)), separators=(",", ":"), allow_nan=False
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
        rewards = [json_number(x) for x in record.rewards.tolist()]
        to_play = record.to_play.tolist()
        values = [json_number(x) for x in record.root_values.tolist()]
        entropy = [json_number(x) for x in policy_entropy(record.policy_targets).tolist()]
        dt = self.step_interval_ns
        if self.step_records == "full":
            legal = [json.dumps(np.flatnonzero(m).tolist()) for m in record.legal_masks]
            policy = [
                "[" + ",".join(map(json_number, row)) + "]"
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
