"""The replay store's format: names, channels, schemas, version, and a game to messages and back.

Writer and reader both encode and decode through this module, so the two cannot drift apart;
docs/replay-format.md describes the layout for readers written elsewhere.
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np
from mcap.writer import CompressionType

from muzero.replay.records import ARRAY_FIELDS, OPTIONAL_STEP_DTYPES, GameRecord

# Version of both the /game summaries (their format_version field) and the segment (the
# format_version of its metadata record); readers refuse anything newer.
FORMAT_VERSION = 1
ARRAYS_ENCODING = "muzero-arrays-v1"
METADATA_NAME = "muzero"
RESERVED_METADATA_KEYS = frozenset({"format_version", "created", "actor", "segment"})
SEGMENT_SUFFIX = ".mcap"
TMP_SUFFIX = ".mcap.tmp"
# The channels the reader decodes; every other one is for viewing.
READ_TOPICS = frozenset({"/arrays", "/game"})
STEP_RECORDS = ("full", "light", "none")

COMPRESSION = {
    "zstd": CompressionType.ZSTD,
    "lz4": CompressionType.LZ4,
    "none": CompressionType.NONE,
    "": CompressionType.NONE,
}

GAME_SCHEMA: dict[str, Any] = {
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

STEP_SCHEMA: dict[str, Any] = {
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

# One /arrays block as read: (start, stop, {field: array of steps [start, stop)}).
Block = tuple[int, int, dict[str, np.ndarray]]


class StoreError(ValueError):
    """A replay-store failure; the message names the file."""


def segment_name(actor: str, seq: int) -> str:
    """The file stem of an actor's segment number ``seq``: ``<actor>-<seq:06d>``."""
    return f"{actor}-{seq:06d}"


def stored_fields(record: GameRecord) -> tuple[str, ...]:
    """The array fields this record writes: all required ones and the optional ones it has."""
    extra = [name for name in OPTIONAL_STEP_DTYPES if getattr(record, name) is not None]
    return (*ARRAY_FIELDS, *extra)


def encode_block(record: GameRecord, start: int, stop: int) -> bytes:
    """The ``/arrays`` payload of steps ``[start, stop)`` of ``record``."""
    names = stored_fields(record)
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


def decode_block(data: bytes) -> tuple[str, Block]:
    """(game_id, block) of an ``/arrays`` payload; the arrays are views into ``data``."""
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
    return str(header["game_id"]), (int(header["start"]), int(header["stop"]), arrays)


def json_number(x: float) -> str:
    """``x`` as a JSON number, or ``null`` where it is not finite."""
    # JSON has no NaN or infinity; null keeps the message parseable by Foxglove.
    return repr(x) if math.isfinite(x) else "null"


def _finite_or_none(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def game_summary(record: GameRecord, blocks: int) -> dict[str, Any]:
    """The ``/game`` message of ``record``, written after its ``blocks`` /arrays messages."""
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
        # Steps whose move was a random exploration move ([] for none, as when the field is absent).
        "explored": [] if record.explored is None else np.flatnonzero(record.explored).tolist(),
    }


def decode_game(summary: dict[str, Any], blocks: list[Block]) -> GameRecord:
    """The game of a ``/game`` summary and its ``/arrays`` blocks (any order); ValueError (or
    KeyError, TypeError, IndexError) naming what is wrong with them."""
    if int(summary["format_version"]) > FORMAT_VERSION:
        raise ValueError(
            f"record format version {summary['format_version']} is newer than this "
            f"muzero reads ({FORMAT_VERSION}); upgrade muzero"
        )
    blocks = sorted(blocks, key=lambda b: b[0])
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
    # An optional array (a record may lack it) must be in every block or in none.
    for name in OPTIONAL_STEP_DTYPES:
        present = sum(name in b[2] for b in blocks)
        if present and present != len(blocks):
            raise ValueError(f"{name} present in {present} of {len(blocks)} array blocks")
        if present:
            arrays[name] = np.concatenate([b[2][name] for b in blocks])
    game = GameRecord(
        **arrays,
        game_id=str(summary["game_id"]),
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
            summary["episode_return"] if summary.get("episode_return") is not None else "nan"
        ),
        explored=_explored_mask(summary.get("explored"), length),
    )
    game.validate()
    return game


def _explored_mask(steps: list[int] | None, length: int) -> np.ndarray | None:
    if not steps:
        return None
    mask = np.zeros(length, np.bool_)
    mask[np.asarray(steps, np.int64)] = True  # an index past the game raises IndexError
    return mask
