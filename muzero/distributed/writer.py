"""The replay store's writer of a Ray run, on the learner's node (a Ray actor of
muzero/distributed/ray_backend.py). Kept apart from torch, so that its process starts fast."""

from __future__ import annotations

import asyncio
import time
from pathlib import Path

from muzero.config import RunConfig
from muzero.distributed.batches import RecordBatch, unpack
from muzero.replay.store import GameWriter
from muzero.training.rundir import (
    RunPaths,
    make_game_writer,
    read_learner_status,
    selfplay_should_wait,
)


class StoreWriter:
    """A Ray actor on the learner's node: the replay store's writer, one `GameWriter` per actor
    (a restarted actor is a new process, with a new name and a new writer)."""

    def __init__(self, config: RunConfig, root: str):
        """Write into the run directory `root`."""
        self.config = config
        self.paths = RunPaths(Path(root))
        self.writers: dict[str, GameWriter] = {}
        self.released = False
        self._waiting = False
        self._status_time = 0.0

    async def write(self, actor: str, batch: RecordBatch) -> None:
        """Write the records of `actor`; return once the learner is within the training ratio."""
        if actor not in self.writers:
            self.writers[actor] = make_game_writer(self.config, self.paths, actor)
        self.writers[actor].write_many(unpack(batch))
        while not self.released and self._should_wait():
            await asyncio.sleep(0.02)

    def _should_wait(self) -> bool:
        t = self.config.training
        if t.train_ratio > 0 and time.monotonic() - self._status_time >= 0.1:
            self._status_time = time.monotonic()
            status = read_learner_status(self.paths)
            self._waiting = status is not None and selfplay_should_wait(
                status["step"], status["positions"], t
            )
        return t.train_ratio > 0 and self._waiting

    async def release(self) -> None:
        """Acknowledge every write at once from now on: the run is ending."""
        self.released = True

    async def close_actor(self, actor: str) -> None:
        """Finish the segment of an actor that is gone."""
        writer = self.writers.pop(actor, None)
        if writer is not None:
            writer.close()

    async def close(self) -> int:
        """Finish every segment; returns the records written."""
        written = sum(w.games_written for w in self.writers.values())
        for writer in self.writers.values():
            writer.close()
        self.writers.clear()
        return written
