"""MCAP replay store: round trips, rotation, metadata, recovery from truncation, SIGKILL, damage."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.data_stream import RecordBuilder
from mcap.reader import make_reader
from mcap.records import Channel, Chunk, Message
from mcap.stream_reader import StreamReader

from muzero.replay.records import ARRAY_FIELDS, OPTIONAL_STEP_DTYPES, GameRecord
from muzero.replay.store import (
    DirectoryTailer,
    GameWriter,
    StoreError,
    load_directory,
    read_games,
    read_metadata,
)
from muzero.replay.store import reader as store_reader
from muzero.replay.store import writer as store_writer

META = {"config": '[game]\nname = "tictactoe"\n', "code_version": "abc1234"}

# (observation shape, dtype, number of actions) of the games the tests write.
KINDS = {
    "tictactoe": ((3, 3, 2), np.int8, 9),
    "minatar": ((10, 10, 4), np.bool_, 6),
    "pixels": ((8, 8, 3), np.uint8, 4),
    "vector": ((4,), np.float32, 2),
}


def make_game(index: int, kind: str = "tictactoe", length: int | None = None) -> GameRecord:
    """A deterministic random game: the same index always gives the same arrays."""
    shape, dtype, num_actions = KINDS[kind]
    rng = np.random.default_rng(index)
    steps = int(rng.integers(1, 10)) if length is None else length
    if dtype == np.float32:
        obs = rng.standard_normal((steps, *shape)).astype(np.float32)
    else:
        obs = rng.integers(0, 2 if dtype == np.bool_ else 100, (steps, *shape)).astype(dtype)
    legal = rng.random((steps, num_actions)) < 0.7
    legal[:, 0] = True
    policy = rng.random((steps, num_actions)).astype(np.float32)
    two_player = kind == "tictactoe"
    explored = rng.random(steps) < 0.3 if index % 2 else None
    return GameRecord(
        observations=obs,
        actions=rng.integers(0, num_actions, steps).astype(np.int64),
        rewards=rng.standard_normal(steps).astype(np.float32),
        to_play=((np.arange(steps) % 2) if two_player else np.zeros(steps)).astype(np.int8),
        legal_masks=legal,
        root_values=rng.uniform(-1, 1, steps).astype(np.float32),
        policy_targets=policy / policy.sum(axis=1, keepdims=True),
        game_id=f"{kind}-{index}",
        game=kind,
        seed=index * 7 + 1,
        checkpoint_step=index * 100,
        terminated=index % 3 != 0,
        created=1_700_000_000.25 + index,
        explored=explored if explored is not None and explored.any() else None,
        # Some games carry f's root values, others not (the field is optional).
        network_values=rng.uniform(-1, 1, steps).astype(np.float32) if index % 3 == 1 else None,
    )


def assert_same(got: GameRecord, want: GameRecord) -> None:
    """Every array (values, dtype, shape) and every scalar field agree."""
    for name in ARRAY_FIELDS:
        a, b = getattr(got, name), getattr(want, name)
        assert a.dtype == b.dtype, name
        assert a.shape == b.shape, name
        np.testing.assert_array_equal(a, b, err_msg=name)
    if want.explored is None:
        assert got.explored is None
    else:
        np.testing.assert_array_equal(got.explored, want.explored, err_msg="explored")
    for name in OPTIONAL_STEP_DTYPES:
        a, b = getattr(got, name), getattr(want, name)
        if b is None:
            assert a is None, name
        else:
            assert a.dtype == b.dtype, name
            np.testing.assert_array_equal(a, b, err_msg=name)
    for name in ("game_id", "game", "seed", "checkpoint_step", "terminated", "created"):
        assert getattr(got, name) == getattr(want, name), name
        assert type(getattr(got, name)) is type(getattr(want, name)), name


def write_games(directory: Path, games: list[GameRecord], **kwargs: Any) -> list[str]:
    """Write games with one writer (closed at the end); return the finished segment paths."""
    with GameWriter(directory, "actor0", META, **kwargs) as writer:
        for game in games:
            writer.write(game)
    return writer.finished_paths


# --------------------------------------------------------------------------------------------
# GameRecord


def test_record_properties_and_outcome() -> None:
    """length, num_actions, num_players and outcome follow the record's definitions."""
    game = make_game(1, "tictactoe", length=5)
    assert (game.length, game.num_actions, game.num_players) == (5, 9, 2)
    # Last mover is player 0 (steps 0, 2, 4): its reward is the outcome from player 0's side.
    assert game.outcome == pytest.approx(float(game.rewards[-1]))
    game.to_play[:] = [1, 0, 1, 0, 1]
    assert game.outcome == pytest.approx(-float(game.rewards[-1]))
    single = make_game(2, "minatar", length=6)
    assert single.num_players == 1
    assert single.outcome == pytest.approx(float(single.rewards.astype(np.float64).sum()))
    empty = make_game(3, "minatar", length=0)
    assert empty.length == 0 and empty.outcome == 0.0
    empty.validate()


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("actions", np.zeros(5, np.int32), "actions has dtype int32"),
        ("rewards", np.zeros(4, np.float32), "rewards has 4 steps"),
        ("legal_masks", np.ones((5, 8), bool), "legal_masks has 8 actions"),
        ("policy_targets", np.zeros(5, np.float32), "policy_targets must be 2-D"),
        ("observations", np.zeros((5, 2), object), "unsupported dtype"),
        ("to_play", [0, 1, 0, 1, 0], "to_play must be a numpy array"),
        ("actions", np.full(5, 9, np.int64), "actions outside"),
        ("network_values", np.zeros(5, np.float64), "network_values must be a float32 array"),
        ("network_values", np.zeros(4, np.float32), r"network_values must be .* shape \(5,\)"),
    ],
)
def test_validate_names_the_problem(field: str, value: object, message: str) -> None:
    """validate() raises ValueError naming the bad field."""
    game = make_game(4, "tictactoe", length=5)
    setattr(game, field, value)
    with pytest.raises(ValueError, match=message):
        game.validate()


# --------------------------------------------------------------------------------------------
# Round trips


def test_round_trip_all_kinds_with_rotation(tmp_path: Path) -> None:
    """Every field and dtype survives, across rotated segments and odd lengths."""
    games = [make_game(i, kind) for i, kind in enumerate(list(KINDS) * 3)]
    games.append(make_game(100, "minatar", length=0))
    games.append(make_game(101, "pixels", length=1))
    paths = write_games(tmp_path, games, games_per_segment=4)
    assert [os.path.basename(p) for p in paths] == [f"actor0-{i:06d}.mcap" for i in range(4)]
    assert not list(tmp_path.glob("*.tmp"))
    back: list[GameRecord] = []
    for path in paths:
        result = read_games(path)
        assert result.problems == [] and result.finished
        back += result.games
    assert len(back) == len(games)
    for got, want in zip(back, games, strict=True):
        assert_same(got, want)
        assert got.observations.flags.writeable
    loaded, warnings = load_directory(tmp_path)
    assert warnings == []
    assert [g.game_id for g in loaded] == [g.game_id for g in games]


def test_write_many_shares_chunks_and_rotates_inside_a_batch(tmp_path: Path) -> None:
    """Games written together round-trip in order, one chunk per segment part of the batch."""
    games = [make_game(i, kind) for i, kind in enumerate(list(KINDS) * 2)]
    with GameWriter(tmp_path, "actor0", META, games_per_segment=3) as writer:
        writer.write_many(games[:5])  # fills segment 0, starts segment 1
        writer.write_many([])
        writer.write_many(games[5:])
    paths = writer.finished_paths
    assert writer.games_written == len(games)
    assert [os.path.basename(p) for p in paths] == [f"actor0-{i:06d}.mcap" for i in range(3)]
    back = [g for p in paths for g in read_games(p).games]
    for got, want in zip(back, games, strict=True):
        assert_same(got, want)
    assert len(back) == len(games)
    with open(paths[0], "rb") as f:
        chunks = [r for r in StreamReader(f, emit_chunks=True).records if isinstance(r, Chunk)]
    assert len(chunks) == 1  # three games, one write: one chunk


def test_write_many_rejects_a_bad_batch_before_writing_any_of_it(tmp_path: Path) -> None:
    """A duplicate id or a bad record inside a batch: StoreError, and none of the batch lands."""
    with GameWriter(tmp_path, "a", {}) as writer:
        with pytest.raises(StoreError, match="'tictactoe-1' written twice"):
            writer.write_many([make_game(0), make_game(1), make_game(1)])
        bad = make_game(3)
        bad.actions = bad.actions[:-1]
        with pytest.raises(StoreError, match="cannot write game"):
            writer.write_many([make_game(2), bad])
        writer.write_many([make_game(0)])
    assert [g.game_id for g in load_directory(tmp_path)[0]] == ["tictactoe-0"]


def test_long_game_split_into_blocks(tmp_path: Path) -> None:
    """A long game spread over many /arrays blocks and chunks comes back whole."""
    game = make_game(5, "minatar", length=300)
    # ~450 bytes a step: 2 KiB blocks give many /arrays messages and several chunks a game.
    (path,) = write_games(
        tmp_path, [game, make_game(6, "minatar")], block_bytes=2048, chunk_size=4096
    )
    result = read_games(path)
    assert result.problems == []
    assert_same(result.games[0], game)
    with open(path, "rb") as f:
        counts = make_reader(f).get_summary().statistics.channel_message_counts
    assert max(counts.values()) > 50


def test_optional_array_in_only_some_blocks_skips_that_game(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A game whose blocks disagree on an optional array is reported, not half loaded."""
    game = make_game(7, "minatar", length=40)
    assert game.network_values is not None
    original = store_writer.encode_block

    def drop_from_later_blocks(record: GameRecord, start: int, stop: int) -> bytes:
        if start == 0 or record.game_id != "minatar-7":
            return original(record, start, stop)
        plain = GameRecord(**{**vars(record), "network_values": None})
        return original(plain, start, stop)

    monkeypatch.setattr(store_writer, "encode_block", drop_from_later_blocks)
    (path,) = write_games(tmp_path, [game, make_game(4, "minatar")], block_bytes=2048)
    result = read_games(path)
    assert [g.game_id for g in result.games] == ["minatar-4"], result.problems
    assert any("network_values present in 1 of" in p and "minatar-7" in p for p in result.problems)


def test_finished_file_is_valid_mcap_for_seeking_readers(tmp_path: Path) -> None:
    """Finished segments open in mcap's seeking reader with JSON-schema'd /step and /game."""
    games = [make_game(i) for i in range(3)]
    (path,) = write_games(tmp_path, games, step_records="full")
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        topics = {c.topic: c for c in summary.channels.values()}
        assert set(topics) == {"/arrays", "/step", "/game"}
        for topic in ("/step", "/game"):
            assert topics[topic].message_encoding == "json"
            assert summary.schemas[topics[topic].schema_id].encoding == "jsonschema"
        steps = [
            json.loads(m.data)
            for _, c, m in reader.iter_messages(topics=["/step"], log_time_order=False)
        ]
        summaries = [
            json.loads(m.data)
            for _, c, m in reader.iter_messages(topics=["/game"], log_time_order=False)
        ]
    assert len(steps) == sum(g.length for g in games)
    first = games[0]
    assert steps[0]["action"] == int(first.actions[0])
    assert steps[0]["legal_actions"] == np.flatnonzero(first.legal_masks[0]).tolist()
    np.testing.assert_allclose(steps[0]["policy_target"], first.policy_targets[0])
    assert [s["game_id"] for s in summaries] == [g.game_id for g in games]
    assert summaries[1]["outcome"] == pytest.approx(games[1].outcome)
    assert summaries[1]["length"] == games[1].length


@pytest.mark.parametrize("step_records", ["none", "light"])
@pytest.mark.parametrize("compression", ["none", "zstd"])
def test_round_trip_options(tmp_path: Path, step_records: str, compression: str) -> None:
    """Round trip without compression and with each step-record option."""
    games = [make_game(i, "vector") for i in range(3)]
    (path,) = write_games(tmp_path, games, step_records=step_records, compression=compression)
    result = read_games(path)
    assert result.problems == []
    for got, want in zip(result.games, games, strict=True):
        assert_same(got, want)


def test_metadata_round_trip(tmp_path: Path) -> None:
    """Caller metadata plus the store's own keys come back, from .tmp and .mcap alike."""
    writer = GameWriter(tmp_path, "actor0", META)
    writer.write(make_game(0))
    tmp_meta = read_metadata(writer.path)  # readable while the segment is still open
    writer.close()
    meta = read_metadata(writer.finished_paths[0])
    assert meta == tmp_meta
    info = meta["muzero"]
    assert info["config"] == META["config"] and info["code_version"] == META["code_version"]
    assert info["format_version"] == "1"
    assert info["actor"] == "actor0" and info["segment"] == "actor0-000000"
    assert abs(float(info["created"]) - time.time()) < 60
    assert read_games(writer.finished_paths[0]).metadata == meta


def test_writer_rejects_bad_input(tmp_path: Path) -> None:
    """Bad metadata, records and ids raise StoreError with the reason."""
    with pytest.raises(StoreError, match="must map str to str"):
        GameWriter(tmp_path, "a", {"config": 3})  # type: ignore[dict-item]
    with pytest.raises(StoreError, match="set by the store"):
        GameWriter(tmp_path, "a", {"created": "now"})
    with pytest.raises(StoreError, match="not a directory"):
        GameWriter(tmp_path / "missing", "a", {})
    with GameWriter(tmp_path, "a", {}) as writer:
        bad = make_game(0)
        bad.rewards = bad.rewards.astype(np.float64)
        with pytest.raises(StoreError, match="rewards has dtype float64"):
            writer.write(bad)
        writer.write(make_game(1))
        with pytest.raises(StoreError, match="written twice"):
            writer.write(make_game(1))
        no_id = make_game(2)
        no_id.game_id = ""
        with pytest.raises(StoreError, match="without a game_id"):
            writer.write(no_id)
    with pytest.raises(StoreError, match="closed"):
        writer.write(make_game(3))


def test_failed_write_abandons_the_segment_but_keeps_earlier_games(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A write that fails half way leaves a .tmp of the earlier games; the next write goes on."""
    writer = GameWriter(tmp_path, "actor0", META, block_bytes=512)
    writer.write(make_game(0, "minatar", length=20))
    first = writer.path
    original = store_writer.encode_block
    calls: list[int] = []

    def fail_on_third_block(*args: Any) -> bytes:
        calls.append(1)
        if len(calls) == 3:
            raise OSError("No space left on device")
        return original(*args)

    monkeypatch.setattr(store_writer, "encode_block", fail_on_third_block)
    with pytest.raises(StoreError, match="No space left"):
        writer.write(make_game(1, "minatar", length=20))
    monkeypatch.undo()
    writer.write(make_game(2, "minatar", length=20))
    writer.close()
    assert [g.game_id for g in read_games(first).games] == ["minatar-0"]
    games, _ = load_directory(tmp_path)
    assert [g.game_id for g in games] == ["minatar-0", "minatar-2"]


def test_restarted_actor_continues_sequence(tmp_path: Path) -> None:
    """A new writer for the same actor never reuses a segment number."""
    write_games(tmp_path, [make_game(0), make_game(1)], games_per_segment=1)
    writer = GameWriter(tmp_path, "actor0", META)
    writer.write(make_game(2))
    assert os.path.basename(writer.path) == "actor0-000002.mcap.tmp"
    writer.close()
    GameWriter(tmp_path, "actor0", META).close()  # a writer that wrote nothing leaves no file
    assert sorted(os.listdir(tmp_path)) == [f"actor0-{i:06d}.mcap" for i in range(3)]


# --------------------------------------------------------------------------------------------
# Recovery


def _segment_with_boundaries(
    directory: Path, games: list[GameRecord], batch: int = 1, **kwargs: Any
) -> tuple[bytes, list[int], list[int]]:
    """Write games `batch` at a time into an open segment; return its bytes and, per game, the
    file size before and after the write that held it."""
    writer = GameWriter(directory, "actor0", META, games_per_segment=1000, **kwargs)
    starts, ends = [], []
    for i in range(0, len(games), batch):
        part = games[i : i + batch]
        starts += [os.path.getsize(writer.path) if writer.path else 0] * len(part)
        writer.write_many(part)
        ends += [os.path.getsize(writer.path)] * len(part)
    with open(writer.path, "rb") as f:
        data = f.read()
    return data, starts, ends


def _record_ends_before_first_chunk(data: bytes) -> set[int]:
    """Byte offsets where a record before the first chunk ends (opcode u8, length u64le)."""
    ends, offset = set(), 8
    while offset + 9 <= len(data) and data[offset] != 0x06:  # 0x06: Chunk
        offset += 9 + int.from_bytes(data[offset + 1 : offset + 9], "little")
        ends.add(offset)
    return ends


@pytest.mark.parametrize(("multi_chunk", "batch"), [(False, 1), (True, 1), (False, 3), (True, 3)])
def test_recovery_after_truncation_at_many_cut_points(
    tmp_path: Path, multi_chunk: bool, batch: int
) -> None:
    """The games whose write ended before the cut come back, intact and in order; nothing raises.

    One chunk per write makes that exact. A batch spread over small chunks may also give back
    its games whose chunks all lie before the cut, never one of a later write."""
    games = [make_game(i, kind) for i, kind in enumerate(["tictactoe", "minatar", "vector"] * 3)]
    games.insert(4, make_game(99, "minatar", length=60))
    src = tmp_path / "src"
    src.mkdir()
    # Small blocks and chunks put cut points between the chunks of one game.
    small = {"block_bytes": 1500, "chunk_size": 2000} if multi_chunk else {}
    data, starts, ends = _segment_with_boundaries(src, games, batch, **small)
    rng = np.random.default_rng(0)
    cuts = {0, 1, 7, 8, 9, len(data)} | set(rng.integers(0, len(data), 150).tolist())
    for end in ends:
        cuts |= {end - 2, end - 1, end, end + 1, end + 9}
    # Cuts between the records before the first chunk (header, metadata) are clean ends, too.
    preamble = _record_ends_before_first_chunk(data)
    path = tmp_path / "cut-000000.mcap.tmp"
    for cut in sorted(c for c in cuts if 0 <= c <= len(data)):
        path.write_bytes(data[:cut])
        result = read_games(path)  # never raises
        done = sum(end <= cut for end in ends)
        begun = sum(start < cut for start in starts)
        n = len(result.games)
        assert done <= n <= (begun if multi_chunk and batch > 1 else done), cut
        for got, expected in zip(result.games, games[:n], strict=True):
            assert_same(got, expected)
        if cut < len(data):
            assert result.problems and all(str(path) in p for p in result.problems), cut
        if 8 < cut < len(data) and cut not in ends and cut not in preamble:
            # Cut inside a record, or cleanly between two chunks of one write.
            joined = "\n".join(result.problems)
            assert "truncated" in joined or "partial game(s)" in joined, cut
        if cut >= 8:
            assert f"recovered {n} complete game(s)" in result.problems[-1], cut


def test_truncated_finished_segment_keeps_every_game(tmp_path: Path) -> None:
    """Losing the summary or footer of a finished file loses no game."""
    games = [make_game(i) for i in range(4)]
    (path,) = write_games(tmp_path, games)
    data = Path(path).read_bytes()
    for cut in (len(data) - 1, len(data) - 8, len(data) - 40, len(data) - 100):
        Path(path).write_bytes(data[:cut])
        result = read_games(path)
        assert [g.game_id for g in result.games] == [g.game_id for g in games]
        assert not result.finished and result.problems


def test_damaged_middle_keeps_games_before_the_damage(tmp_path: Path) -> None:
    """Damage inside a chunk keeps every game before it and names the byte."""
    games = [make_game(i, "minatar") for i in range(6)]
    data, _, ends = _segment_with_boundaries(tmp_path, games)
    path = tmp_path / "damaged-000000.mcap"
    # Past the chunk's opcode, length and (unchecked) message time fields.
    for start in range(ends[2] + 30, ends[3] - 5, max(1, (ends[3] - ends[2]) // 7)):
        damaged = bytearray(data)
        damaged[start : start + 4] = b"\xff\x00\xfe\x01"
        path.write_bytes(bytes(damaged))
        result = read_games(path)
        assert [g.game_id for g in result.games] == [g.game_id for g in games[:3]], start
        assert any(f"{path}: damaged at byte {ends[2]}" in p for p in result.problems), start


def _chunk(records: list[Any], tail: bytes = b"") -> Chunk:
    """An uncompressed chunk without a CRC holding `records`, then the raw bytes `tail`."""
    builder = RecordBuilder()
    for record in records:
        record.write(builder)
    data = builder.end() + tail
    return Chunk(
        message_start_time=0,
        message_end_time=0,
        uncompressed_size=len(data),
        uncompressed_crc=0,
        compression="",
        data=data,
    )


def test_chunk_walk_decodes_only_arrays_and_game_messages(tmp_path: Path) -> None:
    """Messages on other channels are skipped undecoded; a record past the chunk is damage."""
    step = Channel(id=1, topic="/step", message_encoding="json", metadata={}, schema_id=0)
    game = Channel(id=2, topic="/game", message_encoding="json", metadata={}, schema_id=0)
    # Neither message would decode as a game summary: reading them would record a problem.
    junk = Message(channel_id=1, log_time=0, data=b"not json", publish_time=0, sequence=0)
    unknown = Message(channel_id=7, log_time=0, data=b"{", publish_time=0, sequence=0)
    scanner = store_reader.SegmentScanner(str(tmp_path / "x.mcap"))
    games: list[GameRecord] = []
    scanner._handle_chunk(_chunk([step, game, junk, unknown]), games)
    assert scanner.topics == {1: "/step", 2: "/game"}
    assert not games and not scanner.problems
    bad = Message(channel_id=2, log_time=0, data=b"{}", publish_time=0, sequence=0)
    scanner._handle_chunk(_chunk([bad]), games)
    assert "skipped" in scanner.problems[0]  # a /game message is decoded and checked
    overrun = bytes([0x05]) + (100).to_bytes(8, "little") + b"short"
    with pytest.raises(ValueError, match="past its end"):
        scanner._handle_chunk(_chunk([], tail=overrun), games)
    headless = bytes([0x05]) + (3).to_bytes(8, "little") + b"abc"
    with pytest.raises(ValueError, match="no room for its head"):
        scanner._handle_chunk(_chunk([], tail=headless), games)


_CHILD = r"""
import sys
sys.path.insert(0, sys.argv[1])
from tests.replay.test_store import make_game, META
from muzero.replay.store import GameWriter
# Small blocks and chunks: a game spans several chunks, so a kill can leave half a game on disk.
writer = GameWriter(
    sys.argv[2], "killed", META, games_per_segment=7, block_bytes=2048, chunk_size=4096
)
i = 0
while True:
    writer.write(make_game(i, ("tictactoe", "minatar", "pixels")[i % 3], length=40 + i % 9))
    print(i, flush=True)
    i += 1
"""


def test_recovery_after_sigkill(tmp_path: Path) -> None:
    """Every game a killed writer reported flushed is recovered from its files."""
    child = subprocess.Popen(
        [sys.executable, "-c", _CHILD, str(Path(__file__).parents[2]), str(tmp_path)],
        stdout=subprocess.PIPE,
        text=True,
    )
    flushed = []
    try:
        assert child.stdout is not None
        for line in child.stdout:
            flushed.append(int(line))
            if len(flushed) == 60:
                time.sleep(0.002)  # let the kill land inside a later write
                break
    finally:
        os.kill(child.pid, signal.SIGKILL)
        child.wait()
    assert child.returncode == -signal.SIGKILL
    assert len(flushed) == 60
    names = sorted(os.listdir(tmp_path))
    assert any(n.endswith(".mcap.tmp") for n in names) and any(n.endswith(".mcap") for n in names)
    games, warnings = load_directory(tmp_path)
    by_id = {g.game_id: g for g in games}
    for i in flushed:
        want = make_game(i, ("tictactoe", "minatar", "pixels")[i % 3], length=40 + i % 9)
        assert_same(by_id[want.game_id], want)
    assert all(w.startswith(str(tmp_path)) for w in warnings)
    assert sorted(os.listdir(tmp_path)) == names  # recovery deletes nothing


def test_bad_files_reported_by_name_while_others_load(tmp_path: Path) -> None:
    """Garbage, empty and tiny files are named in warnings, kept, and skipped."""
    games = [make_game(i) for i in range(3)]
    write_games(tmp_path, games)
    rng = np.random.default_rng(1)
    (tmp_path / "garbage-000000.mcap").write_bytes(rng.bytes(5000))
    (tmp_path / "empty-000000.mcap").write_bytes(b"")
    (tmp_path / "tiny-000000.mcap.tmp").write_bytes(b"\x89MC")
    (tmp_path / "notes.txt").write_text("not a segment")
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    loaded, warnings = load_directory(tmp_path)
    assert [g.game_id for g in loaded] == [g.game_id for g in games]
    joined = "\n".join(warnings)
    assert f"{tmp_path / 'garbage-000000.mcap'}: not an MCAP file" in joined
    assert f"{tmp_path / 'empty-000000.mcap'}: empty file" in joined
    assert f"{tmp_path / 'tiny-000000.mcap.tmp'}: not an MCAP file" in joined
    assert len(warnings) == 3
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == before
    with pytest.raises(StoreError, match="garbage-000000.mcap: not an MCAP file"):
        read_metadata(tmp_path / "garbage-000000.mcap")
    with pytest.raises(StoreError, match="cannot list"):
        load_directory(tmp_path / "missing")


# --------------------------------------------------------------------------------------------
# Tailing


def test_tailer_returns_each_game_once_across_growth_and_rename(tmp_path: Path) -> None:
    """The tailer follows live writers through rotation without repeats."""
    tailer = DirectoryTailer(tmp_path)
    assert tailer.poll() == []
    writer = GameWriter(tmp_path, "actor0", META, games_per_segment=5)
    seen: list[str] = []
    for i in range(3):
        writer.write(make_game(i))
    seen += [g.game_id for g in tailer.poll()]
    assert seen == ["tictactoe-0", "tictactoe-1", "tictactoe-2"]
    assert tailer.poll() == []
    writer.write(make_game(3))
    writer.write(make_game(4))  # fifth game: the segment is finished and renamed
    writer.write(make_game(5))  # opens the next .tmp
    other = GameWriter(tmp_path, "actor1", META)
    other.write(make_game(50, "minatar"))
    seen += [g.game_id for g in tailer.poll()]
    assert tailer.poll() == []
    writer.close()
    other.close()
    seen += [g.game_id for g in tailer.poll()]
    assert tailer.poll() == []
    assert sorted(seen) == sorted([f"tictactoe-{i}" for i in range(6)] + ["minatar-50"])
    assert len(seen) == len(set(seen))
    assert tailer.warnings == []


def test_tailer_on_a_file_growing_in_arbitrary_pieces(tmp_path: Path) -> None:
    """Partial records at the end of a growing file are retried, never duplicated."""
    games = [make_game(i, kind) for i, kind in enumerate(["tictactoe", "minatar"] * 4)]
    src = tmp_path / "src"
    src.mkdir()
    (path,) = write_games(src, games, block_bytes=1024)
    data = Path(path).read_bytes()
    watched = tmp_path / "watched"
    watched.mkdir()
    tmp = watched / "actor0-000000.mcap.tmp"
    tailer = DirectoryTailer(watched)
    rng = np.random.default_rng(2)
    got: list[GameRecord] = []
    with open(tmp, "wb") as f:
        written = 0
        while written < len(data):
            step = int(rng.integers(1, 700))
            f.write(data[written : written + step])
            f.flush()
            written += step
            got += tailer.poll()
    os.rename(tmp, watched / "actor0-000000.mcap")
    got += tailer.poll()
    # A copy under another name holds the same games: keyed by game_id, none comes back twice.
    shutil.copy(watched / "actor0-000000.mcap", watched / "copy-000000.mcap")
    got += tailer.poll()
    assert [g.game_id for g in got] == [g.game_id for g in games]
    for a, b in zip(got, games, strict=True):
        assert_same(a, b)
    assert tailer.warnings == []


def test_tailer_warns_once_about_a_damaged_finished_segment(tmp_path: Path) -> None:
    """A damaged .mcap is reported once, not on every poll."""
    (tmp_path / "junk-000000.mcap").write_bytes(b"\x00" * 100)
    tailer = DirectoryTailer(tmp_path)
    assert tailer.poll() == [] and tailer.poll() == []
    assert len(tailer.warnings) == 1 and "junk-000000.mcap: not an MCAP file" in tailer.warnings[0]


if __name__ == "__main__":
    sys.exit(pytest.main([__file__]))
