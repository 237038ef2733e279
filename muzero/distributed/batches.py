"""Records on their way from a self-play actor to the store's writer: a batch of records as a
few long arrays, which Ray's serializer moves as whole buffers instead of pickling every small
array of every record (tic-tac-toe: 160 us a record, pickled and unpickled, against a few us).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from muzero.replay.records import GameRecord

_FIELDS = [f.name for f in dataclasses.fields(GameRecord)]


@dataclass
class RecordBatch:
    """Records packed field by field: each per-step array field of every record that has one,
    concatenated along its steps, and the other fields as lists."""

    lengths: np.ndarray  # [N] steps T of each record
    arrays: dict[str, np.ndarray]  # field -> [sum of T over the records that have it, ...]
    present: dict[str, np.ndarray]  # field -> [N] bool: the record has the array (not None)
    values: dict[str, list]  # field -> [N] the scalars of the records


def pack(records: list[GameRecord]) -> RecordBatch:
    """One batch of `records`, which `unpack` returns as equal records."""
    lengths = np.array([r.length for r in records], np.int64)
    arrays, present, values = {}, {}, {}
    for name in _FIELDS:
        column = [getattr(r, name) for r in records]
        if any(isinstance(v, np.ndarray) for v in column):
            present[name] = np.array([v is not None for v in column])
            arrays[name] = np.concatenate([v for v in column if v is not None])
        else:
            values[name] = column
    return RecordBatch(lengths, arrays, present, values)


def unpack(batch: RecordBatch) -> list[GameRecord]:
    """The records of a `pack`ed batch; their arrays are views into the batch's arrays."""
    fields: list[dict] = [{} for _ in batch.lengths]
    for name, array in batch.arrays.items():
        have = batch.present[name]
        parts = np.split(array, np.cumsum(batch.lengths[have])[:-1])
        rows = iter(parts)
        for i, has in enumerate(have):
            fields[i][name] = next(rows) if has else None
    for name, column in batch.values.items():
        for i, value in enumerate(column):
            fields[i][name] = value
    return [GameRecord(**f) for f in fields]
