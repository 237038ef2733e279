"""Records packed for the trip from an actor to the writer come back equal (no Ray needed)."""

import dataclasses
import math

import numpy as np

from muzero.distributed.batches import pack, unpack
from muzero.replay.records import GameRecord


def record(length: int, index: int, explored: bool) -> GameRecord:
    rng = np.random.default_rng(index)
    return GameRecord(
        observations=rng.integers(0, 2, (length, 3, 3, 3)).astype(np.int8),
        actions=rng.integers(0, 9, length),
        rewards=rng.random(length).astype(np.float32),
        to_play=(np.arange(length) % 2).astype(np.int8),
        legal_masks=rng.random((length, 9)) < 0.5,
        root_values=rng.random(length).astype(np.float32),
        policy_targets=rng.random((length, 9)).astype(np.float32),
        game_id=f"actor0-7-{index}",
        game="tictactoe",
        checkpoint_step=20,
        terminated=index % 2 == 0,
        episode_return=1.0 if index == 0 else math.nan,
        explored=rng.random(length) < 0.3 if explored else None,
        network_values=rng.random(length).astype(np.float32),
    )


def test_a_packed_batch_unpacks_to_equal_records():
    records = [record(5, 0, True), record(9, 1, False), record(7, 2, True)]
    batch = pack(records)
    assert batch.lengths.tolist() == [5, 9, 7]
    assert batch.arrays["observations"].shape == (21, 3, 3, 3)
    assert batch.arrays["explored"].shape == (12,)  # the two records that have it
    assert batch.present["explored"].tolist() == [True, False, True]
    for want, got in zip(records, unpack(batch), strict=True):
        for field in dataclasses.fields(GameRecord):
            a, b = getattr(want, field.name), getattr(got, field.name)
            if isinstance(a, np.ndarray):
                assert b.dtype == a.dtype and np.array_equal(a, b), field.name
            elif isinstance(a, float) and math.isnan(a):
                assert math.isnan(b)
            else:
                assert a == b, field.name
